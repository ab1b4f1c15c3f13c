// Validate a .gltf and the files it references with the Khronos glTF validator
// (npm package gltf-validator): print its report and exit 1 on any error.
// Usage: node validate_gltf.mjs FILE.gltf   (NODE_PATH or a local node_modules must hold the package)
import { readFile } from "node:fs/promises";
import { createRequire } from "node:module";
import path from "node:path";

const require = createRequire(path.join(process.cwd(), "noop.js"));
const validator = require("gltf-validator");
const file = process.argv[2];
if (!file) {
  console.error("usage: node validate_gltf.mjs FILE.gltf");
  process.exit(2);
}
const dir = path.dirname(file);
const report = await validator.validateBytes(new Uint8Array(await readFile(file)), {
  uri: path.basename(file),
  maxIssues: 0,
  externalResourceFunction: (uri) => readFile(path.join(dir, decodeURIComponent(uri))).then((b) => new Uint8Array(b)),
});
const counts = report.issues;
console.log(
  `gltf-validator ${report.validatorVersion}: ${file}: ${counts.numErrors} errors, ${counts.numWarnings} warnings, ` +
    `${counts.numInfos} infos, ${counts.numHints} hints; ${report.info?.resources?.length ?? 0} resources`,
);
// The validator does not know EXT_lights_image_based, so it calls the images only the extension
// references "unused" (an info): those are counted, not listed.
const unused = counts.messages.filter((m) => m.code === "UNUSED_OBJECT" && m.severity >= 2);
for (const m of counts.messages.filter((m) => !unused.includes(m))) {
  console.log(`  ${["error", "warning", "info", "hint"][m.severity]} ${m.code} ${m.pointer ?? ""}: ${m.message}`);
}
if (unused.length > 0) console.log(`  info UNUSED_OBJECT x${unused.length} (objects only the unsupported extension references)`);
process.exit(counts.numErrors > 0 ? 1 : 0);
