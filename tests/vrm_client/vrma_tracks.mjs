// Load a VRM Animation with three.js's GLTFLoader and three-vrm's VRMAnimationLoaderPlugin and
// print its humanoid tracks as one JSON object: duration, rest hips position, and per bone the
// key times and values (rotations: x, y, z, w relative to the T-pose as three-vrm normalises them;
// the hips translation in model space).
//
//   node vrma_tracks.mjs NODE_MODULES_DIR FILE.vrma
import { readFileSync } from "node:fs";
import { join } from "node:path";
import { pathToFileURL } from "node:url";

const [modules, file] = process.argv.slice(2);
const load = (path) => import(pathToFileURL(join(modules, path)).href);
const { GLTFLoader } = await load("three/examples/jsm/loaders/GLTFLoader.js");
const { VRMAnimationLoaderPlugin } = await load("@pixiv/three-vrm-animation/lib/three-vrm-animation.module.js");

const warnings = [];
console.warn = (...args) => warnings.push(args.join(" "));
const loader = new GLTFLoader();
loader.register((parser) => new VRMAnimationLoaderPlugin(parser));
const data = readFileSync(file);
const buffer = data.buffer.slice(data.byteOffset, data.byteOffset + data.byteLength);
const gltf = await new Promise((resolve, reject) => loader.parse(buffer, "", resolve, reject));
const animation = gltf.userData.vrmAnimations[0];
const tracks = (map) => Object.fromEntries([...map.entries()].map(([bone, track]) => [bone,
  { times: [...track.times], values: [...track.values] }]));
console.log(JSON.stringify({
  duration: animation.duration,
  restHipsPosition: animation.restHipsPosition.toArray(),
  rotation: tracks(animation.humanoidTracks.rotation),
  translation: tracks(animation.humanoidTracks.translation),
  warnings,
}));
