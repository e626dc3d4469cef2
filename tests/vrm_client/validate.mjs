// Run the Khronos glTF validator on a GLB/VRM file and print its issue counts and messages as
// one JSON object.
//
//   node validate.mjs NODE_MODULES_DIR FILE
import { createRequire } from "node:module";
import { readFileSync } from "node:fs";
import { join } from "node:path";

const [modules, file] = process.argv.slice(2);
const validator = createRequire(join(modules, "noop.js"))("gltf-validator");
const report = await validator.validateBytes(new Uint8Array(readFileSync(file)), { uri: file, maxIssues: 200 });
console.log(JSON.stringify({
  validatorVersion: report.validatorVersion,
  numErrors: report.issues.numErrors,
  numWarnings: report.issues.numWarnings,
  numInfos: report.issues.numInfos,
  messages: report.issues.messages.map((m) => ({ code: m.code, severity: m.severity, pointer: m.pointer,
    message: m.message })),
}));
