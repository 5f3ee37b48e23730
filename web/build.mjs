// Builds the page into dist/: the bundled app (three.js included) and the static files.
import { build } from 'esbuild';
import { copyFileSync, mkdirSync } from 'node:fs';

mkdirSync('dist', { recursive: true });
await build({
  entryPoints: ['src/main.js'],
  bundle: true,
  format: 'esm',
  minify: true,
  sourcemap: true,
  target: ['chrome110', 'firefox115', 'safari16'],
  outfile: 'dist/app.js',
  logLevel: 'warning',
});
// The WebXR emulator for the browser tests (never loaded by the page itself).
await build({
  entryPoints: ['tests/iwer-entry.js'],
  bundle: true,
  format: 'iife',
  outfile: 'dist/test/iwer.js',
  logLevel: 'warning',
});
for (const f of ['index.html', 'style.css']) copyFileSync(`src/${f}`, `dist/${f}`);
