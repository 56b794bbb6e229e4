"""USD export (issue 29): USD's own validation, and USD's own skinning read back against the product's bodies."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

pytest.importorskip("pxr", reason="needs usd-core (pip install 'paak-studio[usd]'; make setup installs it)")

from pxr import Gf, Usd, UsdGeom, UsdShade, UsdSkel, UsdValidation

from paak.batch import USDZ_FILE, _recorded, read_manifest
from paak.body import BodySequence, Skeleton, pose_clip
from paak.cli import main
from paak.errors import InputError
from paak.io.clips import load_clip, save_mesh_clip_npz
from paak.io.gltf_export import Z_UP_TO_Y_UP, PlacedBody, export_glb, scene_export_meshes
from paak.io.scenes import load_scene_mesh
from paak.io.usd_export import PROTOTYPES, build_stage, export_usd, prim_name
from paak.pipeline import DEMO_CLIP, DEMO_SCENE, placed_vertices

ROOT = Path(__file__).resolve().parents[1]
CLIPS = ROOT / "paak" / "resources" / "clips"
FIVE = ("sit_down", "sit_down", "lie_back", "walk", "reach_table")  # the README's five-actor demo
MM = 1e-3


def validation_issues(path: Path) -> list[str]:
    """What USD's validation framework reports for the file, errors and warnings, one line each: every validator
    usd-core registers (stage metadata, composition, the usdz package, skel binding, shading, geometry, ...)."""
    stage = Usd.Stage.Open(str(path))
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    issues = UsdValidation.ValidationContext(validators).Validate(stage)
    return [f"{issue.GetType().displayName} {issue.GetName()}: {issue.GetMessage()}" for issue in issues
            if issue.GetType() in (UsdValidation.ValidationErrorType.Error, UsdValidation.ValidationErrorType.Warn)]


def test_validation_finds_a_stage_without_its_metadata(tmp_path) -> None:
    """The check the exports pass is not empty-handed: a bare stage has three errors."""
    path = tmp_path / "bare.usda"
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.Xform.Define(stage, "/thing")
    stage.Save()
    assert sorted(issue.split(":")[0] for issue in validation_issues(path)) == [
        "Error MissingDefaultPrim", "Error MissingMetersPerUnitMetadata", "Error MissingUpAxisMetadata"]


def _transform(yaw_deg: float, translation: tuple[float, float, float]) -> np.ndarray:
    transform = np.eye(4)
    transform[:3, :3] = Rotation.from_euler("z", yaw_deg, degrees=True).as_matrix()
    transform[:3, 3] = translation
    return transform


def _expected(placed: PlacedBody) -> np.ndarray:
    """The product's body vertices [T, N, 3] in the world frame, turned y up as both exports turn them."""
    return placed_vertices(placed.body, placed.transform) @ Z_UP_TO_Y_UP[:3, :3].T


def usd_skinned_points(stage: Usd.Stage, actor: str, time_code: float) -> np.ndarray:
    """The actor's body at ``time_code`` as UsdSkel computes it (its cache, skeleton, skinning queries), world frame."""
    time = Usd.TimeCode(float(time_code))
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetPrimAtPath(actor))
    assert root, actor
    cache.Populate(root, Usd.PrimDefaultPredicate)
    (binding,) = cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate)
    skeleton_query = cache.GetSkelQuery(binding.GetSkeleton())
    (target,) = binding.GetSkinningTargets()
    points = UsdGeom.Mesh(target.GetPrim()).GetPointsAttr().Get(time)
    assert target.ComputeSkinnedPoints(skeleton_query.ComputeSkinningTransforms(time), points, time)
    to_world = np.array(UsdGeom.Xformable(binding.GetSkeleton().GetPrim()).ComputeLocalToWorldTransform(time))
    return np.array(points, np.float64) @ to_world[:3, :3] + to_world[3, :3]  # USD's matrices act on rows


def _worst_error(stage: Usd.Stage, bodies: list[PlacedBody], frames: int = 3, root: str = "/World") -> float:
    """The largest distance between USD's skinning and the product's vertices, over the actors and ``frames``
    frames of each (first, evenly spaced, last), each at its time code: start frame + frame."""
    worst = 0.0
    for placed in bodies:
        expected = _expected(placed)
        for frame in np.linspace(0, placed.body.num_frames - 1, frames).round().astype(int):
            points = usd_skinned_points(stage, f"{root}/{placed.name}", placed.start_frame + frame)
            worst = max(worst, float(np.abs(points - expected[frame]).max()))
    return worst


@pytest.fixture(scope="module")
def five_bodies() -> list[PlacedBody]:
    """The five demo clips, each placed apart, turned and started later than the one before."""
    posed = {name: pose_clip(load_clip(CLIPS / f"{name}.npz")) for name in set(FIVE)}
    colours = [(0.9, 0.3, 0.2, 1.0), (0.2, 0.6, 0.9, 1.0), (0.3, 0.8, 0.3, 1.0), (0.9, 0.8, 0.2, 1.0),
               (0.6, 0.3, 0.8, 1.0)]
    return [PlacedBody(f"actor_{k}", posed[name], _transform(40 * k - 70, (1.0 + 0.8 * k, 1.5 + 0.3 * k, 0.02 * k)),
                       colours[k], start_frame=7 * k)
            for k, name in enumerate(FIVE)]


@pytest.fixture(scope="module")
def scene_meshes() -> list:
    return scene_export_meshes(load_scene_mesh(DEMO_SCENE))


@pytest.fixture(scope="module")
def five_usdz(tmp_path_factory, five_bodies, scene_meshes) -> Path:
    path = tmp_path_factory.mktemp("usd") / "five.usdz"
    export_usd(path, scene_meshes, five_bodies)
    return path


# ---------------------------------------------------------------- validation and read-back


def test_one_actor_usdz_validates_and_skins_like_the_product(tmp_path, five_bodies, scene_meshes) -> None:
    placed = five_bodies[0]
    path = tmp_path / "one.usdz"
    export_usd(path, scene_meshes, [placed])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["one.usdz"]  # no temporary left
    assert validation_issues(path) == []
    stage = Usd.Stage.Open(str(path))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y and UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetDefaultPrim().GetPath() == "/World"
    assert stage.GetTimeCodesPerSecond() == placed.body.fps == 30
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0, placed.body.num_frames - 1)
    assert _worst_error(stage, [placed], frames=5) < MM


def test_five_actor_usdz_validates_skins_and_shares_one_body(five_usdz, five_bodies) -> None:
    assert validation_issues(five_usdz) == []
    stage = Usd.Stage.Open(str(five_usdz))
    assert _worst_error(stage, five_bodies) < MM
    # The time codes: the clip's rate, each actor from its start frame to its last frame.
    assert stage.GetTimeCodesPerSecond() == 30
    assert stage.GetEndTimeCode() == max(b.start_frame + b.body.num_frames - 1 for b in five_bodies)
    for placed in five_bodies:
        motion = UsdSkel.Animation(stage.GetPrimAtPath(f"/World/{placed.name}/Motion"))
        samples = motion.GetRotationsAttr().GetTimeSamples()
        assert samples == list(range(placed.start_frame, placed.start_frame + placed.body.num_frames))
    # Every actor is a mean-shape mannequin: one body mesh, referenced by the five.
    assert len(stage.GetPrimAtPath(PROTOTYPES).GetAllChildren()) == 1
    roots = [prim for prim in stage.Traverse() if prim.IsA(UsdSkel.Root)]
    assert [prim.GetName() for prim in roots] == [b.name for b in five_bodies]
    # Each actor's box holds every frame of its body (clip frame, under the placement).
    for placed in five_bodies:
        extent = np.array(UsdGeom.Boundable(stage.GetPrimAtPath(f"/World/{placed.name}")).GetExtentAttr().Get())
        vertices = placed.body.vertices.reshape(-1, 3)
        assert np.array_equal(extent, [vertices.min(axis=0), vertices.max(axis=0)])
    # Each actor in its own colour.
    for placed in five_bodies:
        body = stage.GetPrimAtPath(f"/World/{placed.name}/Body")
        material, _ = UsdShade.MaterialBindingAPI(body).ComputeBoundMaterial()
        colour = UsdShade.Shader(material.GetPrim().GetChild("PreviewSurface")).GetInput("diffuseColor").Get()
        assert tuple(colour) == pytest.approx(placed.colour[:3])


def test_usd_and_glb_carry_the_same_mesh_weights_and_bind_pose(tmp_path, five_bodies) -> None:
    from test_export import _Glb

    placed = five_bodies[0]
    export_glb(tmp_path / "one.glb", [], [placed])
    export_usd(tmp_path / "one.usdz", [], [placed])
    glb = _Glb(tmp_path / "one.glb")
    (primitive,) = glb.gltf.meshes[0].primitives
    (skin,) = glb.gltf.skins
    stage = Usd.Stage.Open(str(tmp_path / "one.usdz"))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(f"/World/{placed.name}/Body"))
    binding = UsdSkel.BindingAPI(mesh.GetPrim())
    (skeleton_path,) = binding.GetSkeletonRel().GetForwardedTargets()
    skeleton = UsdSkel.Skeleton(stage.GetPrimAtPath(skeleton_path))
    assert np.array_equal(np.array(mesh.GetPointsAttr().Get()), glb.data(primitive.attributes.POSITION))
    assert np.array_equal(np.array(mesh.GetFaceVertexIndicesAttr().Get()), glb.data(primitive.indices))
    assert np.array_equal(np.array(mesh.GetNormalsAttr().Get()), glb.data(primitive.attributes.NORMAL))
    indices = np.array(binding.GetJointIndicesPrimvar().Get()).reshape(-1, 4)
    assert np.array_equal(indices, glb.data(primitive.attributes.JOINTS_0))
    weights = np.array(binding.GetJointWeightsPrimvar().Get()).reshape(-1, 4)
    assert np.array_equal(weights, glb.data(primitive.attributes.WEIGHTS_0))
    # The same joints in the same order, with the same bind pose.
    names = [glb.gltf.nodes[joint].name.removeprefix(f"{placed.name}_") for joint in skin.joints]
    assert list(skeleton.GetJointNamesAttr().Get()) == names
    binds = np.transpose(np.array(skeleton.GetBindTransformsAttr().Get()), (0, 2, 1))  # rows -> columns
    assert np.abs(np.linalg.inv(binds) - glb.data(skin.inverseBindMatrices)).max() < 1e-6


def test_the_read_back_fails_when_the_bind_pose_is_perturbed(five_usdz, five_bodies) -> None:
    """The check above can fail: 2 mm on one joint's bind translation moves its vertices past the 1 mm bound."""
    stage = Usd.Stage.Open(str(five_usdz))
    skeleton = UsdSkel.Skeleton(stage.GetPrimAtPath(f"{PROTOTYPES}/Body_0/Skeleton"))
    binds = skeleton.GetBindTransformsAttr().Get()
    knee = list(five_bodies[0].body.skeleton.joint_names).index("L_Knee")
    moved = Gf.Matrix4d(binds[knee])
    moved.SetTranslateOnly(moved.ExtractTranslation() + Gf.Vec3d(0.002, 0.0, 0.0))
    binds[knee] = moved
    skeleton.GetBindTransformsAttr().Set(binds)
    assert 1.5 * MM < _worst_error(stage, five_bodies[:1]) < 2.5 * MM


def test_the_file_referenced_into_another_stage_still_skins(tmp_path, five_usdz, five_bodies) -> None:
    """As an asset dropped into a bigger scene (a reference to its default prim): the shared body and the
    skeleton bindings resolve through the reference, the actors skin as before."""
    stage = Usd.Stage.CreateInMemory()
    stage.SetTimeCodesPerSecond(30)  # else USD rescales the asset's time codes to the stage's rate
    stage.DefinePrim("/Room").GetReferences().AddReference(str(five_usdz))
    assert _worst_error(stage, five_bodies, root="/Room") < MM


def test_actors_named_like_the_worlds_scopes_are_renamed(five_bodies) -> None:
    stage = build_stage([], [dataclasses.replace(five_bodies[0], name="Looks"),
                             dataclasses.replace(five_bodies[1], name="Scene")])
    assert {prim.GetName() for prim in stage.GetPrimAtPath("/World").GetChildren()} >= {"Looks_2", "Scene_2"}
    assert stage.GetPrimAtPath("/World/Looks").IsA(UsdGeom.Scope)


def test_usda_is_the_same_stage_as_text(tmp_path, five_bodies, five_usdz) -> None:
    path = tmp_path / "five.usda"
    export_usd(path, [], five_bodies[:2])
    assert path.read_text().startswith("#usda 1.0")
    assert validation_issues(path) == []
    assert _worst_error(Usd.Stage.Open(str(path)), five_bodies[:2]) < MM


def test_a_mesh_sequence_is_time_sampled_points(tmp_path, five_bodies) -> None:
    source = five_bodies[4].body
    clip_path = tmp_path / "mesh.npz"
    save_mesh_clip_npz(clip_path, source.vertices[::20], source.faces, source.joints[::20], source.fps)
    placed = PlacedBody("mesh", pose_clip(load_clip(clip_path)), _transform(-45, (3.0, 2.0, 0.1)), start_frame=4)
    assert placed.body.skeleton is None
    path = tmp_path / "mesh.usdz"
    export_usd(path, [], [placed])
    assert validation_issues(path) == []
    stage = Usd.Stage.Open(str(path))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/mesh/Body"))
    assert mesh.GetPointsAttr().GetTimeSamples() == [4 + t for t in range(placed.body.num_frames)]
    assert not mesh.GetNormalsAttr().HasAuthoredValue()  # the viewer's own, right for every frame
    expected = _expected(placed)
    to_world = np.array(mesh.ComputeLocalToWorldTransform(0))
    for frame in range(placed.body.num_frames):
        points = np.array(mesh.GetPointsAttr().Get(4 + frame), np.float64) @ to_world[:3, :3] + to_world[3, :3]
        assert np.abs(points - expected[frame]).max() < MM


def test_scene_objects_keep_their_colours_and_points(tmp_path, scene_meshes) -> None:
    stage = build_stage(scene_meshes, [])
    meshes = [UsdGeom.Mesh(prim) for prim in stage.Traverse() if prim.IsA(UsdGeom.Mesh)]
    assert len(meshes) == sum(len(mesh.primitives) for mesh in scene_meshes)
    parts = [part for mesh in scene_meshes for part in mesh.primitives]
    for mesh, part in zip(meshes, parts, strict=True):
        assert np.abs(np.array(mesh.GetPointsAttr().Get()) - part.vertices @ Z_UP_TO_Y_UP[:3, :3].T).max() < 1e-6
        material, _ = UsdShade.MaterialBindingAPI(mesh.GetPrim()).ComputeBoundMaterial()
        shader = UsdShade.Shader(material.GetPrim().GetChild("PreviewSurface"))
        assert tuple(shader.GetInput("diffuseColor").Get()) == pytest.approx(part.colour[:3])
        assert shader.GetInput("opacity").Get() == pytest.approx(part.colour[3])


# ---------------------------------------------------------------- generated skeletons: exact answers


def _random_rigid(rng: np.random.Generator, count: tuple[int, ...]) -> np.ndarray:
    matrices = np.tile(np.eye(4), (*count, 1, 1))
    matrices[..., :3, :3] = Rotation.random(int(np.prod(count)), random_state=rng).as_matrix().reshape(*count, 3, 3)
    matrices[..., :3, 3] = rng.uniform(-1.0, 1.0, (*count, 3))
    return matrices


@given(seed=st.integers(0, 2**32 - 1), joints=st.integers(1, 7), frames=st.integers(1, 4),
       start=st.integers(0, 40), fps=st.sampled_from([24.0, 30.0, 60.0]))
def test_usd_skinning_of_a_generated_skeleton_equals_ours(seed, joints, frames, start, fps) -> None:
    """Any tree of joints, rigid poses and binds (not only the mannequin's translation-only binds), any four
    weights per vertex: UsdSkel's skinning of the export equals the Skeleton's own, at every frame."""
    rng = np.random.default_rng(seed)
    vertices = 12
    parents = np.array([-1] + [int(rng.integers(0, j)) for j in range(1, joints)])
    weights = rng.dirichlet(np.ones(4), vertices).astype(np.float32)
    weights[rng.random((vertices, 4)) < 0.3] = 0.0
    weights[:, 0] += weights.sum(axis=1) == 0  # at least one influence
    weights /= weights.sum(axis=1, keepdims=True)
    skeleton = Skeleton(
        joint_names=tuple(f"j{k}" for k in range(joints)), parents=parents,
        world_transforms=_random_rigid(rng, (frames, joints)).astype(np.float32),
        inverse_bind=_random_rigid(rng, (joints,)).astype(np.float32),
        bind_vertices=rng.uniform(-1.0, 1.0, (vertices, 3)).astype(np.float32),
        skin_joints=rng.integers(0, joints, (vertices, 4)), skin_weights=weights)
    posed = skeleton.skinned_vertices()
    faces = np.array([[0, 1, 2], [2, 3, 4], [5, 6, 7], [8, 9, 10], [9, 10, 11]])
    body = BodySequence(vertices=posed, faces=faces, joints=posed[:, :1], parts=np.zeros(vertices, np.int8),
                        sample=np.arange(vertices), fps=fps, source_frames=np.arange(frames), skeleton=skeleton)
    placed = PlacedBody("generated", body, _random_rigid(rng, ()), start_frame=start)
    stage = build_stage([], [placed])
    assert stage.GetTimeCodesPerSecond() == fps
    expected = _expected(placed)
    for frame in range(frames):
        assert np.abs(usd_skinned_points(stage, "/World/generated", start + frame) - expected[frame]).max() < 1e-4


# ---------------------------------------------------------------- bad input, the command line, batch


def test_a_wrong_suffix_is_one_line_and_writes_nothing(tmp_path, five_bodies) -> None:
    with pytest.raises(InputError, match=r"scene\.usd: a USD export must end in \.usdz or \.usda or \.usdc"):
        export_usd(tmp_path / "scene.usd", [], five_bodies[:1])
    assert list(tmp_path.iterdir()) == []


def test_cli_refuses_a_bad_usd_output_before_placing(tmp_path, capsys) -> None:
    assert main(["place", str(DEMO_SCENE), str(DEMO_CLIP), "--usdz", str(tmp_path / "x.usda")]) == 2
    assert capsys.readouterr().err == f"paak: {tmp_path / 'x.usda'}: a USD export must end in .usdz\n"
    assert list(tmp_path.iterdir()) == []


def test_without_usd_core_the_message_says_how_to_install_it(monkeypatch, tmp_path, capsys) -> None:
    monkeypatch.setitem(sys.modules, "pxr", None)  # ``from pxr import ...`` now raises ImportError
    monkeypatch.delitem(sys.modules, "paak.io.usd_export")
    assert main(["populate", str(DEMO_SCENE), str(DEMO_CLIP), "--usdz", str(tmp_path / "x.usdz")]) == 2
    assert capsys.readouterr().err == "paak: USD export needs Pixar's usd-core: pip install 'paak-studio[usd]'\n"


def test_batch_usdz_adds_the_file_to_every_job(tmp_path) -> None:
    manifest = tmp_path / "jobs.jsonl"
    manifest.write_text('{"scene": "a.glb", "clip": "c.npz"}\n{"scene": "a.glb", "clips": ["c.npz", "d.npz"]}\n')
    plain, with_usdz = read_manifest(manifest, "active", 0), read_manifest(manifest, "active", 0, usdz=True)
    assert all(USDZ_FILE not in job.outputs for job in plain)
    assert [job.outputs for job in with_usdz] == [(*job.outputs, USDZ_FILE) for job in plain]
    assert [job.id for job in with_usdz] == [job.id for job in plain]
    # A job done before without --usdz is not done with it: a rerun with --usdz runs it again.
    folder = tmp_path / plain[0].id
    folder.mkdir()
    for name in plain[0].outputs:
        (folder / name).write_bytes(b"")
    (folder / "status.json").write_text('{"status": "ok"}')
    assert _recorded(folder, plain[0]) is not None and _recorded(folder, with_usdz[0]) is None


@pytest.mark.slow  # the placement search
def test_place_usdz_and_usda_skin_like_place_npz(tmp_path) -> None:
    paths = {suffix: tmp_path / f"demo.{suffix}" for suffix in ("usdz", "usda", "npz")}
    assert main(["place", str(DEMO_SCENE), str(DEMO_CLIP), "--usdz", str(paths["usdz"]), "--usda",
                 str(paths["usda"]), "--npz", str(paths["npz"])]) == 0
    with np.load(paths["npz"]) as npz:
        expected = npz["vertices"] @ Z_UP_TO_Y_UP[:3, :3].T
    for suffix in ("usdz", "usda"):
        assert validation_issues(paths[suffix]) == []
        stage = Usd.Stage.Open(str(paths[suffix]))
        for frame in (0, len(expected) // 2, len(expected) - 1):
            points = usd_skinned_points(stage, f"/World/{DEMO_CLIP.stem}", frame)
            assert np.abs(points - expected[frame]).max() < MM, (suffix, frame)


@pytest.mark.slow  # two placement searches
def test_populate_usdz_skins_every_actor_like_populate_npz(tmp_path) -> None:
    out = {suffix: tmp_path / f"two.{suffix}" for suffix in ("usdz", "npz", "json")}
    assert main(["populate", str(DEMO_SCENE), str(DEMO_CLIP), "--count", "2", "--usdz", str(out["usdz"]),
                 "--npz", str(out["npz"]), "--json", str(out["json"])]) == 0
    assert validation_issues(out["usdz"]) == []
    actors = json.loads(out["json"].read_text())["actors"]
    stage = Usd.Stage.Open(str(out["usdz"]))
    with np.load(out["npz"]) as npz:
        for k, actor in enumerate(actors):
            expected = npz[f"vertices_{k}"] @ Z_UP_TO_Y_UP[:3, :3].T
            for frame in (0, len(expected) // 2, len(expected) - 1):
                points = usd_skinned_points(stage, f"/World/{prim_name(actor['name'], 'actor')}",
                                            actor["start_frame"] + frame)
                assert np.abs(points - expected[frame]).max() < MM, (actor["name"], frame)


@pytest.mark.slow  # the placement search, in a batch job's function (no Ray)
def test_a_batch_job_with_usdz_writes_a_valid_usdz(tmp_path) -> None:
    from paak.batch import run_job

    manifest = tmp_path / "jobs.jsonl"
    manifest.write_text(f'{{"scene": "{DEMO_SCENE}", "clip": "{DEMO_CLIP}"}}\n')
    (job,) = read_manifest(manifest, "active", 0, usdz=True)
    result = run_job(job, None)
    assert result.ok and set(result.files) == set(job.outputs)
    (tmp_path / USDZ_FILE).write_bytes(result.files[USDZ_FILE])
    assert validation_issues(tmp_path / USDZ_FILE) == []

