// Validates a .glb with the Khronos glTF validator and prints its report as JSON.
// Usage: VINECS_GLTF_VALIDATOR=<npm prefix holding node_modules/gltf-validator> node validate_gltf.js file.glb
// Exit status: 0 when the report has no errors, 1 otherwise, 2 when the validator is missing.
'use strict';
const fs = require('fs');
const path = require('path');
const dir = process.env.VINECS_GLTF_VALIDATOR || '.';
let validator;
try {
    validator = require(require.resolve('gltf-validator', {
        paths: [dir, path.join(dir, 'node_modules'), path.join(dir, 'lib', 'node_modules')],
    }));
} catch (e) {
    console.error('gltf-validator not found under ' + dir + ': ' + e.message);
    process.exit(2);
}
const file = process.argv[2];
const bytes = new Uint8Array(fs.readFileSync(file));
validator.validateBytes(bytes, { maxIssues: 200, format: 'glb' }).then((report) => {
    console.log(JSON.stringify(report, null, 1));
    process.exit(report.issues.numErrors > 0 ? 1 : 0);
}, (err) => {
    console.error('validation failed: ' + err);
    process.exit(1);
});
