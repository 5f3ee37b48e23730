// End-to-end tests in a real browser against a real `tandem serve` (simulated session of
// experiment-1): the desktop view and panel, then the WebXR mode under the IWER emulator.
// Run by scripts/test-web, which starts the server and sets TANDEM_URL.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { fileURLToPath } from 'node:url';
import { launch, open, listener, state, waitState, pixelStats } from './harness.mjs';

const IWER = fileURLToPath(new URL('../dist/test/iwer.js', import.meta.url));
let desktop, page, second, observer;

before(async () => {
  desktop = await launch();
  page = await open(desktop);
  // What the server sends every page (the state read back in the tests): a second app page
  // for the shared highlight, and a plain protocol client.
  second = await open(desktop);
  observer = await listener(desktop);
});
after(async () => { await desktop?.close(); });

const maxAbs = (v) => Math.max(...v.map(Math.abs));

test('the page loads and the 3-D canvas is not blank', async () => {
  await page.waitForTimeout(1000);
  const shot = await page.locator('#view canvas').screenshot();
  const s = await pixelStats(page, shot);
  assert.ok(s.pixels > 100000, `canvas of ${s.pixels} pixels`);
  assert.ok(s.std > 12, `luminance std ${s.std.toFixed(1)}: an empty canvas is flat`);
  assert.ok(s.colours > 200, `${s.colours} distinct colours`);
  const welcome = await page.evaluate(() => window.tandem.welcome);
  assert.equal(welcome.version, 1);
  assert.equal(welcome.can_control, true, 'loopback: the page may control');
});

test('the robot moves between two screenshots', async () => {
  const [s0, shot0] = [await state(page), await page.locator('#view canvas').screenshot()];
  await page.waitForTimeout(1500);
  const [s1, shot1] = [await state(page), await page.locator('#view canvas').screenshot()];
  const st = await pixelStats(page, shot0, shot1);
  assert.ok(st.changed > 0.002, `${(100 * st.changed).toFixed(2)} % of the pixels changed`);
  const dq = maxAbs(s1.q.map((q, i) => q - s0.q[i]));
  assert.ok(dq > 1e-3, `joints moved ${dq} rad between the screenshots`);
  // The live plots draw the errors' histories.
  for (const id of ['plot-position', 'plot-pointing', 'plot-reaction']) {
    const plot = await pixelStats(page, await page.locator(`#${id}`).screenshot());
    assert.ok(plot.colours > 3 && plot.std > 2, `${id}: ${JSON.stringify(plot)}`);
  }
  const panel = await page.locator('#status').innerText();
  assert.match(panel, /position error\s+0\.\d{3} m/);
});

test('clicking circle puts the controller in circle mode (read back from the server)', async () => {
  await page.click('button[data-mode="circle"]');
  const s = await waitState(observer, (s) => s.requested_mode === 'circle' && s.mode === 'circle');
  assert.ok(s.circle.length > 10, 'the circle path is sent');
  await page.waitForFunction(() => document.querySelector('button[data-mode="circle"]').classList.contains('active'));
  const acks = await page.evaluate(() => window.tandem.acks);
  assert.equal(acks.at(-1).applied.mode, 'circle');
  // Every page shows the same choice highlighted.
  await second.waitForFunction(() => document.querySelector('button[data-mode="circle"]').classList.contains('active'));
});

test('the 90° toggle changes the pointing set-point', async () => {
  const before = await state(observer);
  assert.equal(before.theta_d_deg, 5);
  await page.click('button[data-theta="90"]');
  await waitState(observer, (s) => s.theta_d_deg === 90);
  await page.waitForFunction(() => document.querySelector('button[data-theta="90"]').classList.contains('active'));
});

// A new user in headless Chromium (software GL, one page open): a click must show as applied
// within 100 ms. Timed in the page: from the click event's time stamp (when the browser took
// the input) to the animation frame after the button turned active (the frame that shows it).
// Its own browser: the other tests' second app page would share the one software GPU process.
// And the other tests' two app pages are frozen meanwhile (their tasks, drawing included, do not
// run): each draws its own view in software on the same two cores, which a user with one page
// open does not have.
test('a click on a mode button shows as applied within 100 ms on the software renderer', async () => {
  const frozen = await Promise.all([page, second].map(async (p) => {
    const cdp = await desktop.newCDPSession(p);
    await cdp.send('Page.setWebLifecycleState', { state: 'frozen' });
    return cdp;
  }));
  const alone = await launch();
  const solo = await open(alone);
  const gpu = await solo.evaluate(() => window.tandem.gpu);
  assert.ok(gpu.software, `expected a software renderer, got ${gpu.name}`);
  await solo.evaluate(() => {
    window.__clicks = [];
    document.addEventListener('click', (e) => {
      const b = e.target.closest('[data-mode]');
      if (!b) return;
      const rec = { mode: b.dataset.mode, t0: e.timeStamp, shown: null };
      window.__clicks.push(rec);
      const obs = new MutationObserver(() => {
        if (!b.classList.contains('active')) return;
        obs.disconnect();
        requestAnimationFrame(() => { rec.shown = performance.now(); });
      });
      obs.observe(b, { attributes: true, attributeFilter: ['class'] });
    }, true);
  });
  const centre = async (mode) => {
    const box = await solo.locator(`button[data-mode="${mode}"]`).boundingBox();
    return [box.x + box.width / 2, box.y + box.height / 2];
  };
  const at = { follow: await centre('follow'), circle: await centre('circle') };
  // Alternate, starting with the mode that is not the current one (each click changes it).
  const first = (await state(solo)).requested_mode === 'follow' ? 1 : 0;
  const n = 12;
  for (let i = 0; i < n; i++) {
    await solo.mouse.click(...at[(i + first) % 2 ? 'circle' : 'follow']);
    await solo.waitForFunction((k) => window.__clicks[k]?.shown != null, i, { polling: 10, timeout: 10000 });
    await solo.waitForTimeout(250);
  }
  const ms = (await solo.evaluate(() => window.__clicks.map((c) => c.shown - c.t0))).sort((a, b) => a - b);
  const view = await solo.evaluate(() => window.tandem.view);
  const median = (ms[n / 2 - 1] + ms[n / 2]) / 2;
  console.log(`click → shown on ${gpu.name}: median ${median.toFixed(1)} ms, max ${ms.at(-1).toFixed(1)} ms over ${n} clicks [${ms.map((x) => x.toFixed(0)).join(' ')}]; drawing cost ${view.costMs.toFixed(1)} ms, gap ${view.gapMs.toFixed(1)} ms`);
  await alone.close();
  for (const cdp of frozen) await cdp.send('Page.setWebLifecycleState', { state: 'active' });
  assert.equal(ms.length, n);
  assert.ok(median <= 100, `median ${median.toFixed(1)} ms`);
});

test('stop brings the robot to rest', async () => {
  await page.click('button[data-mode="stop"]');
  await waitState(observer, (s) => s.requested_mode === 'stop');
  // Target and pointing axis frozen (at 90° the pointing task is satisfied): the joints settle.
  const s = await waitState(observer, (s) => maxAbs(s.qd) < 0.005, 30000);
  assert.equal(s.mode, 'stop');
});

test('WebXR under IWER (Quest 3): immersive mode, head pose as head input, trigger on the menu', async () => {
  // The desktop pages stop drawing (two cores: one renderer at a time).
  await page.close();
  await second.close();
  const xr = await launch();
  try {
    await xr.addInitScript({ path: IWER });
    const p = await open(xr);
    await p.waitForSelector('#xr:not([hidden])', { timeout: 10000 });
    await p.evaluate(() => { window.__xrDevice.position.set(0, 1.6, 0); window.__xrDevice.quaternion.set(0, 0, 0, 1); });
    await p.click('#xr');
    await p.waitForFunction(() => window.tandem.xr?.presenting, null, { timeout: 10000 });
    const xrState = await p.evaluate(() => ({ ...window.tandem.xr, background: window.tandem.sceneBackground() }));
    assert.equal(xrState.mode, 'immersive-ar', 'Quest 3 offers passthrough');
    assert.notEqual(xrState.blend, 'opaque', 'the objects are blended over the real scene');
    assert.equal(xrState.background, null, 'no background drawn over the passthrough');

    // The viewer pose reaches the server as the head input (default calibration: the
    // reference space's origin at the operator's start point (1.35, 0) on the floor z = −0.8,
    // facing the robot along −x).
    let s = await waitState(observer, (s) => s.head_source === 'xr' && s.head_status === 'tracking' && Math.abs(s.head_raw[2] - 0.8) < 1e-3);
    assert.ok(Math.abs(s.head_raw[0] - 1.35) < 1e-3 && Math.abs(s.head_raw[1]) < 1e-3, `head ${s.head_raw}`);
    assert.ok(s.line_of_sight[0] < -0.99, `line of sight ${s.line_of_sight}`);

    // The emulated trigger on the in-world "follow" button changes the mode.
    const button = await p.evaluate(() => window.tandem.xrMenu.buttonPosition('follow'));
    await p.evaluate(([x, y, z]) => {
      const c = window.__xrDevice.controllers.right;
      c.position.set(x, y, z + 0.25);
      c.quaternion.set(0, 0, 0, 1);
    }, button);
    await p.waitForTimeout(200);
    await p.evaluate(() => window.__xrDevice.controllers.right.updateButtonValue('trigger', 1));
    await p.waitForTimeout(200);
    await p.evaluate(() => window.__xrDevice.controllers.right.updateButtonValue('trigger', 0));
    await waitState(observer, (s) => s.requested_mode === 'follow' && s.mode === 'follow');
    // The in-world menu shows the state and highlights the active choice.
    await p.waitForFunction(() => window.tandem.xrMenu.status.userData.text.startsWith('follow'));
    await p.waitForFunction(() => window.tandem.xrMenu.buttons.every((b) => b.userData.active === ['follow', '90°'].includes(b.userData.label)));

    // The target follows the headset: step 0.3 m to the left and turn 20° left; the target is
    // d in front of the head point in use (the head, or its projection on the task limit
    // sphere: Algorithm 1) along the new line of sight (2).
    const before = (await state(observer)).target;
    await p.evaluate(() => {
      const h = (20 * Math.PI) / 180 / 2;
      window.__xrDevice.position.set(-0.3, 1.6, 0);
      window.__xrDevice.quaternion.set(0, Math.sin(h), 0, Math.cos(h));
    });
    s = await waitState(observer, (s) => s.head_status === 'tracking' && Math.abs(s.head_raw[1] + 0.3) < 1e-3);
    const d = 0.3; // the controller's `d` (docs/equations.md, Parameters)
    s = await waitState(observer, (s) => {
      const expected = s.head_used.map((h, i) => h + d * s.line_of_sight[i]);
      return Math.abs(s.head_raw[1] + 0.3) < 1e-3 && Math.hypot(...s.target.map((t, i) => t - expected[i])) < 1e-3;
    });
    assert.ok(s.target[1] < before[1] - 0.2, `target moved left: ${before} → ${s.target}`);

    // Calibration: squeezing the controller takes a point (its tip paired with the tool's).
    await p.evaluate(() => window.__xrDevice.controllers.right.updateButtonValue('squeeze', 1));
    await p.waitForTimeout(200);
    await p.evaluate(() => window.__xrDevice.controllers.right.updateButtonValue('squeeze', 0));
    await waitState(observer, (s) => s.calibration.points === 1);
    await p.evaluate(() => window.tandem.send({ type: 'calibration_reset' }));
    await waitState(observer, (s) => s.calibration.points === 0);

    // Leaving immersive mode gives the head input back to the session. (The emulator's
    // canvas covers the page in immersive mode: the button is pressed from script.)
    await p.evaluate(() => document.getElementById('xr').click());
    await waitState(observer, (s) => s.head_source === 'session');
  } finally {
    await xr.close();
  }
});
