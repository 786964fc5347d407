// Validates a .glb with the Khronos glTF validator (npm `gltf-validator`, installed by
// scripts/setup-tests.sh into .local/gltf-validator) and prints every issue it reports.
// Exit status: 0 when there are no errors and no warnings, 1 otherwise, 2 on usage errors.
//
//   node scripts/validate-gltf.mjs motion.glb
import { readFile } from "node:fs/promises";
import { createRequire } from "node:module";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";

const here = dirname(fileURLToPath(import.meta.url));
const require = createRequire(join(here, "..", ".local", "gltf-validator", "package.json"));
const validator = require("gltf-validator");

const path = process.argv[2];
if (!path) {
  console.error("usage: node scripts/validate-gltf.mjs FILE.glb");
  process.exit(2);
}
const bytes = new Uint8Array(await readFile(path));
const report = await validator.validateBytes(bytes, { maxIssues: 0 });
const issues = report.issues;
for (const m of issues.messages) {
  const severity = ["error", "warning", "info", "hint"][m.severity];
  console.log(`${severity} ${m.code} ${m.pointer ?? ""} ${m.message}`);
}
console.log(
  `${path}: ${issues.numErrors} errors, ${issues.numWarnings} warnings, ${issues.numInfos} infos, ${issues.numHints} hints (validator ${report.validatorVersion})`,
);
const info = report.info ?? {};
console.log(`${info.animationCount ?? 0} animations, ${info.drawCallCount ?? 0} draw calls, ${info.totalVertexCount ?? 0} vertices, ${info.totalTriangleCount ?? 0} triangles, up to ${info.maxInfluences ?? 0} joints per vertex`);
process.exit(issues.numErrors + issues.numWarnings > 0 ? 1 : 0);
