// HTTPS and WSS (`tandem serve --tls`) as a headset on the LAN meets them: scripts/test-web
// runs this inside a private network namespace (nothing leaves it) against a server bound to
// a non-loopback address with a self-signed certificate, which Chromium is told to accept by
// its public key's fingerprint ($TANDEM_SPKI), as the user accepts it on the headset's
// warning page after comparing the printed fingerprint.
import { test, after } from 'node:test';
import assert from 'node:assert/strict';
import { fileURLToPath } from 'node:url';
import { URL_BASE, launch, open, state, waitState } from './harness.mjs';

const IWER = fileURLToPath(new URL('../dist/test/iwer.js', import.meta.url));
const contexts = [];
after(async () => { for (const c of contexts) await c.close(); });
const context = async () => { const c = await launch(); contexts.push(c); return c; };

test('over HTTPS the page is a secure context and the token works over WSS', async () => {
  assert.match(URL_BASE, /^https:\/\/192\.0\.2\.10:\d+\/\?token=[0-9a-f]{32}$/);
  const page = await open(await context());
  const info = await page.evaluate(() => ({ secure: window.isSecureContext, protocol: location.protocol, welcome: window.tandem.welcome }));
  assert.equal(info.protocol, 'https:');
  assert.equal(info.secure, true, 'WebXR needs a secure context');
  assert.equal(info.welcome.token_required, true);
  assert.equal(info.welcome.can_control, true, 'the token in the URL, sent in hello over WSS');
  await page.click('button[data-mode="circle"]');
  await waitState(page, (s) => s.requested_mode === 'circle');
  const acks = await page.evaluate(() => window.tandem.acks);
  assert.equal(acks.at(-1).applied.mode, 'circle');
  await page.close();
});

test('over WSS without the token the page is view-only', async () => {
  const page = await open(await context(), URL_BASE.replace(/\?.*$/, ''));
  assert.equal(await page.evaluate(() => window.tandem.welcome.can_control), false);
  const before = await state(page);
  await page.evaluate(() => window.tandem.send({ type: 'command', id: 77, mode: 'stop' }));
  await page.waitForFunction(() => window.tandem.errors.some((e) => e.id === 77), null, { timeout: 5000 });
  assert.equal(await page.evaluate(() => window.tandem.errors.find((e) => e.id === 77).code), 'unauthorized');
  const s = await waitState(page, (s) => s.seq > before.seq + 5);
  assert.equal(s.requested_mode, before.requested_mode);
  await page.close();
});

test('an immersive session under the emulator over HTTPS streams the head pose', async () => {
  const xr = await context();
  await xr.addInitScript({ path: IWER });
  const p = await open(xr);
  await p.waitForSelector('#xr:not([hidden])', { timeout: 10000 });
  await p.evaluate(() => { window.__xrDevice.position.set(0, 1.6, 0); window.__xrDevice.quaternion.set(0, 0, 0, 1); });
  await p.click('#xr');
  await p.waitForFunction(() => window.tandem.xr?.presenting, null, { timeout: 10000 });
  assert.equal(await p.evaluate(() => window.tandem.xr.mode), 'immersive-ar');
  // The viewer pose reaches the controller as its head input (default calibration: the
  // operator's start point (1.35, 0) on the floor z = −0.8).
  const s = await waitState(p, (s) => s.head_source === 'xr' && s.head_status === 'tracking' && Math.abs(s.head_raw[2] - 0.8) < 1e-3);
  assert.ok(Math.abs(s.head_raw[0] - 1.35) < 1e-3, `head ${s.head_raw}`);
  await p.evaluate(() => document.getElementById('xr').click());
  await waitState(p, (s) => s.head_source === 'session');
});
