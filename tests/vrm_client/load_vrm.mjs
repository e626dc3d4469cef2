// Load a VRM with three.js's GLTFLoader and three-vrm's VRMLoaderPlugin, as a web client does,
// and print what the client found as one JSON object: the VRM version, meta, humanoid bones
// (bone -> node name), spring joints and chains (node names, root to tail), colliders.
//
//   node load_vrm.mjs NODE_MODULES_DIR FILE.vrm
//
// Textures are not decoded (node has no image decoder): each becomes an empty THREE.Texture.
import { readFileSync } from "node:fs";
import { join } from "node:path";
import { pathToFileURL } from "node:url";

const [modules, file] = process.argv.slice(2);
const load = (path) => import(pathToFileURL(join(modules, path)).href);
const THREE = await load("three/build/three.module.js");
const { GLTFLoader } = await load("three/examples/jsm/loaders/GLTFLoader.js");
const { VRMLoaderPlugin } = await load("@pixiv/three-vrm/lib/three-vrm.module.js");

const warnings = [];
console.warn = (...args) => warnings.push(args.join(" "));
let texturesRequested = 0;
const loader = new GLTFLoader();
loader.register((parser) => new VRMLoaderPlugin(parser));
loader.register(() => ({
  name: "blank_textures",
  loadTexture: () => {
    texturesRequested += 1;
    return Promise.resolve(new THREE.Texture());
  },
}));

const data = readFileSync(file);
const buffer = data.buffer.slice(data.byteOffset, data.byteOffset + data.byteLength);
const gltf = await new Promise((resolve, reject) => loader.parse(buffer, "", resolve, reject));
const vrm = gltf.userData.vrm;
if (!vrm) {
  console.log(JSON.stringify({ error: "no VRM found by VRMLoaderPlugin", warnings }));
  process.exit(1);
}
const bones = {};
for (const [name, bone] of Object.entries(vrm.humanoid.humanBones)) {
  if (bone && bone.node) bones[name] = bone.node.name;
}
const joints = [...(vrm.springBoneManager ? vrm.springBoneManager.joints : [])];
const byBone = new Map(joints.map((j) => [j.bone, j]));
const chains = [];
for (const j of joints) {
  const parentJoint = j.bone.parent && byBone.get(j.bone.parent);
  if (parentJoint && parentJoint.child === j.bone) continue; // not the root of its chain
  const chain = [j.bone.name];
  let k = j;
  while (k && k.child) {
    chain.push(k.child.name);
    k = byBone.get(k.child);
  }
  chains.push(chain);
}
const first = joints[0];
console.log(JSON.stringify({
  metaVersion: vrm.meta.metaVersion,
  meta: vrm.meta,
  humanBones: bones,
  springJoints: joints.length,
  springChains: chains,
  firstJointSettings: first ? { stiffness: first.settings.stiffness, dragForce: first.settings.dragForce,
    gravityPower: first.settings.gravityPower, hitRadius: first.settings.hitRadius } : null,
  colliders: vrm.springBoneManager ? vrm.springBoneManager.colliders.length : 0,
  meshes: (() => { let n = 0; vrm.scene.traverse((o) => { if (o.isSkinnedMesh) n += 1; }); return n; })(),
  texturesRequested,
  warnings,
}));
