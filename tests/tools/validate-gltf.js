// Validate a .glb/.gltf with the Khronos glTF validator; print its report's counts and first
// messages as JSON on stdout. Usage: node validate-gltf.js FILE
const fs = require("fs");
const path = require("path");
const validator = require("gltf-validator");

const file = process.argv[2];
const external = (uri) => new Promise((resolve, reject) => {
  try {
    resolve(new Uint8Array(fs.readFileSync(path.join(path.dirname(file), decodeURIComponent(uri)))));
  } catch (e) {
    reject(e.toString());
  }
});
validator.validateBytes(new Uint8Array(fs.readFileSync(file)), { maxIssues: 100, externalResourceFunction: external })
  .then((report) => {
    const issues = report.issues;
    console.log(JSON.stringify({ errors: issues.numErrors, warnings: issues.numWarnings, infos: issues.numInfos,
      messages: issues.messages.filter((m) => m.severity < 2).slice(0, 20) }));
  })
  .catch((e) => { console.error(String(e)); process.exit(2); });
