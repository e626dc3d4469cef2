"""A tiny ASCII FBX 7.4 file written in the tests: skinned_gltf_builder's ladder (10 vertices,
8 triangles) on its 3-joint chain root -> mid -> tip, one skin cluster a joint, or the ladder
alone without a skeleton. Only the records an importer needs: the header, the global axes, the
objects (mesh geometry and model, limb nodes, skin and clusters) and their connections."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from skinned_gltf_builder import DENSE_WEIGHTS, FACES, JOINT_WORLD, VERTICES

JOINT_NAMES = ("root", "mid", "tip")
_GEOMETRY, _MESH, _SKIN = 1000, 2000, 4000


def _numbers(values) -> str:
    return ",".join(f"{float(v):.9g}" if isinstance(v, (float, np.floating)) else str(int(v))
                    for v in np.asarray(values).ravel().tolist())


def _array(name: str, values, indent: str) -> str:
    values = np.asarray(values).ravel()
    return f"{indent}{name}: *{len(values)} {{\n{indent}\ta: {_numbers(values)}\n{indent}}}\n"


def _translation_matrix(t) -> np.ndarray:
    """16 numbers of a translation, as FBX stores a matrix (translation in the last four)."""
    m = np.eye(4)
    m[3, :3] = t
    return m.ravel()


def fbx_text(skinned: bool = True) -> str:
    """The FBX file's text."""
    polygon = FACES.astype(np.int64).copy()
    polygon[:, 2] = -polygon[:, 2] - 1  # the last index of a polygon is stored as -(i + 1)
    objects = (f'\tGeometry: {_GEOMETRY}, "Geometry::ladder", "Mesh" {{\n'
               + _array("Vertices", VERTICES, "\t\t") + _array("PolygonVertexIndex", polygon, "\t\t")
               + '\t\tGeometryVersion: 124\n\t}\n'
               + f'\tModel: {_MESH}, "Model::ladder", "Mesh" {{\n\t\tVersion: 232\n\t}}\n')
    connections = [f'\tC: "OO",{_GEOMETRY},{_MESH}\n', f'\tC: "OO",{_MESH},0\n']
    if skinned:
        objects += f'\tDeformer: {_SKIN}, "Deformer::Skin", "Skin" {{\n\t\tVersion: 101\n\t}}\n'
        connections.append(f'\tC: "OO",{_SKIN},{_GEOMETRY}\n')
        for j, name in enumerate(JOINT_NAMES):
            bone, attribute, cluster = 3000 + j, 3100 + j, 5000 + j
            local = JOINT_WORLD[j] - (JOINT_WORLD[j - 1] if j else 0.0)
            objects += (f'\tNodeAttribute: {attribute}, "NodeAttribute::{name}", "LimbNode" {{\n'
                        f'\t\tTypeFlags: "Skeleton"\n\t}}\n'
                        f'\tModel: {bone}, "Model::{name}", "LimbNode" {{\n\t\tVersion: 232\n'
                        f'\t\tProperties70:  {{\n\t\t\tP: "Lcl Translation", "Lcl Translation", "", "A",'
                        f'{_numbers(local)}\n\t\t}}\n\t}}\n')
            rows = np.flatnonzero(DENSE_WEIGHTS[:, j] > 0)
            objects += (f'\tDeformer: {cluster}, "SubDeformer::{name}", "Cluster" {{\n\t\tVersion: 100\n'
                        + _array("Indexes", rows, "\t\t") + _array("Weights", DENSE_WEIGHTS[rows, j], "\t\t")
                        + _array("Transform", _translation_matrix(-JOINT_WORLD[j]), "\t\t")
                        + _array("TransformLink", _translation_matrix(JOINT_WORLD[j]), "\t\t") + "\t}\n")
            connections += [f'\tC: "OO",{attribute},{bone}\n', f'\tC: "OO",{bone},{3000 + j - 1 if j else 0}\n',
                            f'\tC: "OO",{cluster},{_SKIN}\n', f'\tC: "OO",{bone},{cluster}\n']
    return ("; FBX 7.4.0 project file\n"
            "FBXHeaderExtension:  {\n\tFBXHeaderVersion: 1003\n\tFBXVersion: 7400\n}\n"
            "GlobalSettings:  {\n\tVersion: 1000\n\tProperties70:  {\n"
            '\t\tP: "UpAxis", "int", "Integer", "",1\n\t\tP: "UpAxisSign", "int", "Integer", "",1\n'
            '\t\tP: "FrontAxis", "int", "Integer", "",2\n\t\tP: "FrontAxisSign", "int", "Integer", "",1\n'
            '\t\tP: "CoordAxis", "int", "Integer", "",0\n\t\tP: "CoordAxisSign", "int", "Integer", "",1\n'
            '\t\tP: "UnitScaleFactor", "double", "Number", "",1\n\t}\n}\n'
            "Objects:  {\n" + objects + "}\n"
            "Connections:  {\n" + "".join(connections) + "}\n")


def write_fbx(path: Path, skinned: bool = True) -> Path:
    path.write_text(fbx_text(skinned))
    return path
