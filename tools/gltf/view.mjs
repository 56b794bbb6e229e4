// Load a GLB headless with three.js's GLTFLoader, play every animation and print what a viewer would show as JSON.
// Usage: node view.mjs FILE.glb [--frames N]   (N evenly spaced times from 0 to the longest duration, default 5)
import { readFile } from "node:fs/promises";
import * as THREE from "three";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";

const args = process.argv.slice(2);
const path = args[0];
const framesAt = args.indexOf("--frames");
const frames = framesAt >= 0 ? Number(args[framesAt + 1]) : 5;
if (!path || !(frames >= 1)) {
  console.error("usage: node view.mjs FILE.glb [--frames N]");
  process.exit(2);
}

const bytes = await readFile(path);
const buffer = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
const gltf = await new Promise((resolve, reject) => new GLTFLoader().parse(buffer, "", resolve, reject));
const scene = gltf.scene;

const mixers = gltf.animations.map((clip) => {
  const mixer = new THREE.AnimationMixer(scene);
  const action = mixer.clipAction(clip);
  // Hold the last key at t = duration instead of wrapping to the first.
  action.setLoop(THREE.LoopOnce, 1);
  action.clampWhenFinished = true;
  action.play();
  return mixer;
});
const duration = Math.max(0, ...gltf.animations.map((clip) => clip.duration));
const times = Array.from({ length: frames }, (_, i) => (frames === 1 ? 0 : (duration * i) / (frames - 1)));

const meshes = [];
scene.traverse((object) => {
  if (object.isMesh) meshes.push(object);
});
const animated = meshes.filter((mesh) => mesh.isSkinnedMesh || mesh.morphTargetInfluences?.length);

// World-space box of a mesh as three draws it: morph targets and bone matrices applied per vertex.
function worldBox(mesh) {
  const box = new THREE.Box3();
  const vertex = new THREE.Vector3();
  const count = mesh.geometry.attributes.position.count;
  for (let i = 0; i < count; i++) {
    mesh.getVertexPosition(i, vertex);
    box.expandByPoint(vertex.applyMatrix4(mesh.matrixWorld));
  }
  return { min: box.min.toArray(), max: box.max.toArray() };
}

function pose(time) {
  for (const mixer of mixers) mixer.setTime(time);
  scene.updateMatrixWorld(true);
  for (const mesh of animated) if (mesh.isSkinnedMesh) mesh.skeleton.update();
}

pose(0);
const staticBox = new THREE.Box3();
for (const mesh of meshes) if (!animated.includes(mesh)) staticBox.expandByObject(mesh, true);

const boxes = animated.map((mesh) => ({ name: mesh.name, skinned: !!mesh.isSkinnedMesh, boxes: [] }));
for (const time of times) {
  pose(time);
  animated.forEach((mesh, k) => boxes[k].boxes.push(worldBox(mesh)));
}

console.log(JSON.stringify({
  meshes: meshes.length,
  skinned_meshes: meshes.filter((mesh) => mesh.isSkinnedMesh).length,
  morph_meshes: meshes.filter((mesh) => !mesh.isSkinnedMesh && mesh.morphTargetInfluences?.length).length,
  animations: gltf.animations.map((clip) => ({ name: clip.name, duration: clip.duration, tracks: clip.tracks.length })),
  times,
  static_box: staticBox.isEmpty() ? null : { min: staticBox.min.toArray(), max: staticBox.max.toArray() },
  animated: boxes,
}));
