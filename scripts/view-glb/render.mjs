// node render.mjs TOOLS_DIR OUT_DIR FILE.glb...: renders each .glb with three.js in headless
// Chromium to OUT_DIR/<name>.png (640x480) and prints what three.js loaded. With VIEW_GLB_TIMES
// set (e.g. "0,0.5,1.9"), each file's first animation is played to each of those times in
// seconds instead, to OUT_DIR/<name>-t<time>.png. TOOLS_DIR holds
// node_modules with three and playwright-core (scripts/view-glb.sh installs them there).
// A tiny http server on 127.0.0.1 serves page.html, three.js and the files: module scripts and
// import maps are not allowed from file:// pages.
import http from 'http';
import fs from 'fs';
import path from 'path';
import {createRequire} from 'module';
import {fileURLToPath} from 'url';

const [toolsArg, outDir, ...files] = process.argv.slice(2);
const tools = path.resolve(toolsArg);
const here = path.dirname(fileURLToPath(import.meta.url));
const three = path.join(tools, 'node_modules/three');
const {chromium} = createRequire(path.join(tools, 'package.json'))('playwright-core');
const types = {'.html': 'text/html', '.js': 'text/javascript', '.mjs': 'text/javascript',
               '.glb': 'model/gltf-binary'};

const server = http.createServer((req, res) => {
  const p = decodeURIComponent(new URL(req.url, 'http://x').pathname);
  let file = null;
  if (p === '/favicon.ico') { res.writeHead(204).end(); return; }  // Chromium asks; none is needed
  if (p === '/page.html') file = path.join(here, 'page.html');
  else if (p.startsWith('/three/')) file = path.join(three, path.normalize(p.slice(7)).replace(/^(\.\.[/\\])+/, ''));
  else if (p.startsWith('/model/')) file = files[Number(p.slice(7).split('.')[0])];
  if (!file || !fs.existsSync(file) || !fs.statSync(file).isFile()) { res.writeHead(404).end(); return; }
  res.writeHead(200, {'Content-Type': types[path.extname(file)] ?? 'application/octet-stream'});
  fs.createReadStream(file).pipe(res);
});
await new Promise(ok => server.listen(0, '127.0.0.1', ok));
const base = `http://127.0.0.1:${server.address().port}`;

// No GPU here: WebGL runs on SwiftShader, which recent Chromium only allows when asked.
const browser = await chromium.launch({
  executablePath: '/usr/bin/chromium',
  args: ['--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist'],
});
let failed = false;
try {
  fs.mkdirSync(outDir, {recursive: true});
  const times = process.env.VIEW_GLB_TIMES ? process.env.VIEW_GLB_TIMES.split(',') : [null];
  for (const [i, f] of files.entries()) for (const time of times) {
    const page = await browser.newPage({viewport: {width: 640, height: 480}});
    const logs = [];
    page.on('console', m => { if (m.type() === 'error' || m.type() === 'warning') logs.push(`${m.type()}: ${m.text()}`); });
    page.on('pageerror', e => logs.push(`pageerror: ${e}`));
    const t0 = Date.now();
    await page.goto(`${base}/page.html?model=/model/${i}.glb` + (time === null ? '' : `&time=${time}`));
    await page.waitForFunction(() => window.viewGlb && window.viewGlb.done, null, {timeout: 120000});
    const r = await page.evaluate(() => window.viewGlb);
    const png = path.join(outDir, path.basename(f, '.glb') + (time === null ? '' : `-t${time}`) + '.png');
    if (r.error) { failed = true; console.log(`${f}: ERROR ${r.error}`); }
    else {
      await page.locator('canvas').screenshot({path: png});
      console.log(`${f} -> ${png} (${Date.now() - t0} ms)\n  ${JSON.stringify(r.info)}`);
    }
    for (const l of logs) console.log(`  ${l}`);
    await page.close();
  }
} finally {
  await browser.close();
  server.close();
}
process.exit(failed ? 1 : 0);
