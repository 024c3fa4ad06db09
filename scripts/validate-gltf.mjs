// Validate glTF/GLB files with the Khronos glTF validator (npm `gltf-validator`).
//
// Usage: node scripts/validate-gltf.mjs FILE.glb [FILE ...]
// Prints one summary line per file (counts and the first messages) and exits 1 when any file
// has validation errors or cannot be read, 2 on bad usage.
import { readFile } from "node:fs/promises";
import path from "node:path";
import validator from "gltf-validator";

const SEVERITY = ["error", "warning", "info", "hint"];
const SHOWN = 3;

async function validate(file) {
  const bytes = await readFile(file);
  const report = await validator.validateBytes(new Uint8Array(bytes), {
    uri: path.basename(file),
    maxIssues: 200,
    externalResourceFunction: (uri) =>
      readFile(path.resolve(path.dirname(file), decodeURIComponent(uri))).then(
        (data) => new Uint8Array(data),
      ),
  });
  const issues = report.issues;
  const first = (severity) =>
    issues.messages
      .filter((m) => m.severity === severity)
      .slice(0, SHOWN)
      .map((m) => `${SEVERITY[severity]} ${m.code} at ${m.pointer ?? m.offset ?? "?"}: ${m.message}`);
  const shown = [...first(0), ...first(1), ...first(2)];
  const line =
    `${file}: ${issues.numErrors} errors, ${issues.numWarnings} warnings, ` +
    `${issues.numInfos} infos, ${issues.numHints} hints` +
    (shown.length ? ` | ${shown.join(" | ")}` : "");
  console.log(line);
  return issues.numErrors === 0;
}

const files = process.argv.slice(2);
if (files.length === 0) {
  console.error("usage: node scripts/validate-gltf.mjs FILE.glb [FILE ...]");
  process.exit(2);
}
let ok = true;
for (const file of files) {
  try {
    ok = (await validate(file)) && ok;
  } catch (err) {
    console.log(`${file}: cannot validate: ${err}`);
    ok = false;
  }
}
process.exit(ok ? 0 : 1);
