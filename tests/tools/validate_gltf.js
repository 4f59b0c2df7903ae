// Runs the Khronos glTF validator on one file and prints its report as JSON.
// usage: node validate_gltf.js FILE.glb   (NODE_PATH must hold gltf-validator)
// Exit code: 0 when the report has no errors, 1 when it has, 2 when it could not run.
const fs = require('fs');
let validator;
try {
  validator = require('gltf-validator');
} catch (e) {
  console.error('gltf-validator is not installed (bash setup.sh build installs it): ' + e.message);
  process.exit(2);
}
const file = process.argv[2];
const bytes = new Uint8Array(fs.readFileSync(file));
validator.validateBytes(bytes, {uri: file, maxIssues: 50})
  .then((report) => {
    console.log(JSON.stringify({errors: report.issues.numErrors, warnings: report.issues.numWarnings,
                                infos: report.issues.numInfos, messages: report.issues.messages}, null, 1));
    process.exit(report.issues.numErrors === 0 ? 0 : 1);
  })
  .catch((e) => {
    console.error('validation failed: ' + e);
    process.exit(2);
  });
