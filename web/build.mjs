// Builds the page into dist/: the bundled app (three.js included) and the static files. A file
// is written only when its content changed, so that a rebuild of the same sources leaves
// dist/ untouched and cargo does not rebuild the crate that embeds it (crates/web/build.rs).
import { build } from 'esbuild';
import { mkdirSync, readFileSync, writeFileSync } from 'node:fs';
import { dirname } from 'node:path';

function writeIfChanged(path, contents) {
  let old = null;
  try {
    old = readFileSync(path);
  } catch {
    // not built yet
  }
  if (old === null || !old.equals(Buffer.from(contents))) {
    mkdirSync(dirname(path), { recursive: true });
    writeFileSync(path, contents);
  }
}

async function bundle(options) {
  const result = await build({ ...options, write: false, logLevel: 'warning' });
  for (const f of result.outputFiles) writeIfChanged(f.path, f.contents);
}

await bundle({
  entryPoints: ['src/main.js'],
  bundle: true,
  format: 'esm',
  minify: true,
  sourcemap: true,
  target: ['chrome110', 'firefox115', 'safari16'],
  outfile: 'dist/app.js',
});
// The WebXR emulator for the browser tests (never loaded by the page itself).
await bundle({
  entryPoints: ['tests/iwer-entry.js'],
  bundle: true,
  format: 'iife',
  outfile: 'dist/test/iwer.js',
});
for (const f of ['index.html', 'style.css']) writeIfChanged(`dist/${f}`, readFileSync(`src/${f}`));
