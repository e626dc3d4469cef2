"""Base colours of glTF primitives, read from the file's materials by our own glTF reader.

A primitive's colour at a point is its material's pbrMetallicRoughness.baseColorFactor, times
the baseColorTexture sampled at the TEXCOORD_n its `texCoord` names (KHR_texture_transform's
offset, rotation, scale and texCoord applied; other texture extensions ignored), times COLOR_0
when present. VRM/MToon files are read the same way: their exporters write the base colour
texture as the glTF material's baseColorTexture. Images come from bufferViews (compressed ones
included), base64 data URIs or files inside the file's folder; the EXT_texture_webp source is
preferred to the plain one, and Pillow decodes PNG, JPEG and WebP after checking the size.
Texels are the nearest ones, wrapped by the sampler's REPEAT, MIRRORED_REPEAT or CLAMP_TO_EDGE.
Colours are optional: a broken image or material is warned about and gives the factor colour
(or no colour), never an error.
"""

from __future__ import annotations

import io
import warnings
from dataclasses import dataclass

import numpy as np

from drive_core.errors import DriveFormatError
from drive_core.io.gltf_document import MALFORMED, MAX_EXTERNAL_BYTES, GltfDocument, read_reference

REPEAT, MIRRORED_REPEAT, CLAMP_TO_EDGE = 10497, 33648, 33071
MAX_TEXTURE_BYTES = 8192 * 8192 * 4  # width * height * 4 (RGBA) of the largest image decoded
WEBP_EXTENSION = "EXT_texture_webp"
TRANSFORM_EXTENSION = "KHR_texture_transform"
_UV_LIMIT = 1e6  # texture coordinates are clipped to +-this before sampling (NaN reads as 0)
#: The key of a trimesh geometry's metadata that carries its SurfaceColour (see drive_core.io.gltf_scene).
METADATA_KEY = "gltf_surface_colour"


@dataclass(frozen=True)
class SurfaceColour:
    """How one primitive is coloured. factor: (4,) float64 RGBA in [0, 1]; texture: (H, W, 4)
    uint8 or None, sampled at uv: (V, 2) float64 per vertex (texture transform applied, glTF
    convention: (0, 0) is the image's top-left corner) with wrap: the sampler's (wrapS, wrapT);
    vertex_rgba: (V, 4) float64 in [0, 1] (COLOR_0) or None."""

    factor: np.ndarray
    texture: np.ndarray | None = None
    uv: np.ndarray | None = None
    wrap: tuple[int, int] = (REPEAT, REPEAT)
    vertex_rgba: np.ndarray | None = None

    def at(self, corners: np.ndarray, bary: np.ndarray) -> np.ndarray:
        """(M, 4) RGBA in [0, 1] at M points given by their triangles' corner vertices (M, 3)
        and barycentric coordinates (M, 3)."""
        rgba = np.tile(self.factor, (len(corners), 1))
        if self.texture is not None:
            rgba *= sample_texture(self.texture, np.einsum("mk,mkj->mj", bary, self.uv[corners]), self.wrap)
        if self.vertex_rgba is not None:
            rgba *= np.einsum("mk,mkj->mj", bary, self.vertex_rgba[corners])
        return rgba


def _wrapped(index: np.ndarray, size: int, mode: int) -> np.ndarray:
    """Texel indices (M,) int64 brought into [0, size) by a glTF wrap mode (unknown modes repeat)."""
    if mode == CLAMP_TO_EDGE:
        return np.clip(index, 0, size - 1)
    if mode == MIRRORED_REPEAT:
        index = np.mod(index, 2 * size)
        return np.where(index < size, index, 2 * size - 1 - index)
    return np.mod(index, size)


def sample_texture(texture: np.ndarray, uv: np.ndarray, wrap: tuple[int, int] = (REPEAT, REPEAT)) -> np.ndarray:
    """Nearest texel of texture (H, W, 4) uint8 at uv (M, 2) in the glTF convention, wrapped by
    (wrapS, wrapT) -> (M, 4) float64 in [0, 1]."""
    h, w = texture.shape[:2]
    uv = np.clip(np.nan_to_num(np.asarray(uv, dtype=np.float64)), -_UV_LIMIT, _UV_LIMIT)
    col = _wrapped(np.floor(uv[:, 0] * w).astype(np.int64), w, wrap[0])
    row = _wrapped(np.floor(uv[:, 1] * h).astype(np.int64), h, wrap[1])
    return texture[row, col].astype(np.float64) / 255.0


def decode_image(data: bytes) -> np.ndarray:
    """(H, W, 4) uint8 RGBA pixels of PNG/JPEG/WebP bytes; ValueError when the image is larger
    than MAX_TEXTURE_BYTES (checked from the header, before decoding) or cannot be decoded."""
    from PIL import Image

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)  # the size is checked here
            with Image.open(io.BytesIO(data)) as image:
                width, height = image.size
                if width * height * 4 > MAX_TEXTURE_BYTES:
                    raise ValueError(f"{width}x{height} pixels is over the limit of {MAX_TEXTURE_BYTES} bytes")
                pixels = np.asarray(image.convert("RGBA"), dtype=np.uint8)
    except ValueError:
        raise
    except Exception as exc:  # Pillow raises anything from OSError to struct.error on broken images
        raise ValueError(f"cannot decode it ({type(exc).__name__}: {exc})") from None
    if pixels.ndim != 3 or min(pixels.shape[:2]) == 0:
        raise ValueError("it has no pixels")
    return pixels


def _image_bytes(doc: GltfDocument, index: int) -> bytes:
    """The encoded bytes of image `index`: its bufferView, data URI or file inside the file's folder."""
    image = doc.item(doc.gltf.images, index, "a texture's source")
    if image.bufferView is not None:
        data, start, length, _ = doc.view_data(image.bufferView, f"image {index}")
        return bytes(data[start:start + length])
    uri = image.uri
    if not isinstance(uri, str):
        raise doc.fail(f"image {index} has neither a bufferView nor a uri")
    return read_reference(doc.path, uri, f"image {index}", MAX_EXTERNAL_BYTES)


def _texture_image(doc: GltfDocument, texture, images: dict) -> np.ndarray | None:
    """(H, W, 4) uint8 pixels of a texture's image (the EXT_texture_webp source first), decoded
    once per image into `images`; None with a warning when it cannot be read."""
    webp = (texture.extensions or {}).get(WEBP_EXTENSION)
    index = webp.get("source") if isinstance(webp, dict) and webp.get("source") is not None else texture.source
    if index not in images:
        try:
            images[index] = decode_image(_image_bytes(doc, index))
        except (DriveFormatError, *MALFORMED) as exc:
            problem = str(exc) if isinstance(exc, DriveFormatError) else f"{doc.path}: image {index}: {exc}"
            warnings.warn(f"{problem}; using the material's base colour factor", stacklevel=2)
            images[index] = None
    return images[index]


def _uv_matrix(info) -> tuple[np.ndarray, int]:
    """((2, 3) float64 affine map of texture coordinates, texCoord set) of a textureInfo with its
    KHR_texture_transform (T * R * S as the extension defines them)."""
    ext = (info.extensions or {}).get(TRANSFORM_EXTENSION) or {}
    ox, oy = (float(v) for v in ext.get("offset", (0.0, 0.0)))
    sx, sy = (float(v) for v in ext.get("scale", (1.0, 1.0)))
    c, s = np.cos(float(ext.get("rotation", 0.0))), np.sin(float(ext.get("rotation", 0.0)))
    return np.array([[c * sx, s * sy, ox], [-s * sx, c * sy, oy]]), int(ext.get("texCoord", info.texCoord or 0))


def _attributes(primitive) -> dict:
    attrs = primitive.attributes
    return {k: v for k, v in (attrs if isinstance(attrs, dict) else vars(attrs)).items() if v is not None}


def _vertex_rgba(doc: GltfDocument, attrs: dict, n_vertices: int, what: str) -> np.ndarray | None:
    """(V, 4) float64 COLOR_0 (alpha 1 for VEC3), or None when the primitive has none."""
    if "COLOR_0" not in attrs:
        return None
    colours = doc.accessor(attrs["COLOR_0"], f"{what} COLOR_0").astype(np.float64)
    if colours.shape not in ((n_vertices, 3), (n_vertices, 4)):
        raise doc.fail(f"{what} COLOR_0 has shape {colours.shape}, expected ({n_vertices}, 3 or 4)")
    return np.concatenate([colours, np.ones((n_vertices, 4 - colours.shape[1]))], axis=1)


def _textured(doc: GltfDocument, info, attrs: dict, n_vertices: int, images: dict, what: str) -> dict:
    """SurfaceColour fields texture, uv, wrap of a baseColorTexture (none when it is unusable)."""
    texture = doc.item(doc.gltf.textures, info.index, f"{what} baseColorTexture")
    pixels = _texture_image(doc, texture, images)
    if pixels is None:
        return {}
    matrix, texcoord = _uv_matrix(info)
    if f"TEXCOORD_{texcoord}" not in attrs:
        warnings.warn(f"{doc.path}: {what} has no TEXCOORD_{texcoord} for its texture; using the base colour "
                      "factor", stacklevel=3)
        return {}
    uv = doc.accessor(attrs[f"TEXCOORD_{texcoord}"], f"{what} TEXCOORD_{texcoord}").astype(np.float64)
    if uv.shape != (n_vertices, 2):
        raise doc.fail(f"{what} TEXCOORD_{texcoord} has shape {uv.shape}, expected ({n_vertices}, 2)")
    sampler = None if texture.sampler is None else doc.item(doc.gltf.samplers, texture.sampler, f"{what} sampler")
    wrap = (REPEAT, REPEAT) if sampler is None else (sampler.wrapS or REPEAT, sampler.wrapT or REPEAT)
    return dict(texture=pixels, uv=uv @ matrix[:, :2].T + matrix[:, 2], wrap=wrap)


def _primitive_colour(doc: GltfDocument, mesh: int, primitive: int, n_vertices: int,
                      images: dict) -> SurfaceColour | None:
    what = f"mesh {mesh} primitive {primitive}"
    prim = doc.item(doc.item(doc.gltf.meshes, mesh, what).primitives, primitive, what)
    attrs = _attributes(prim)
    vertex_rgba = _vertex_rgba(doc, attrs, n_vertices, what)
    if prim.material is None:
        return None if vertex_rgba is None else SurfaceColour(np.ones(4), vertex_rgba=vertex_rgba)
    pbr = doc.item(doc.gltf.materials, prim.material, f"{what} material").pbrMetallicRoughness
    factor = np.ones(4) if pbr is None or pbr.baseColorFactor is None else np.asarray(pbr.baseColorFactor, float)
    if factor.shape != (4,) or not np.all(np.isfinite(factor)):
        raise doc.fail(f"{what}: baseColorFactor must be 4 finite numbers")
    texture = {} if pbr is None or pbr.baseColorTexture is None else _textured(
        doc, pbr.baseColorTexture, attrs, n_vertices, images, what)
    return SurfaceColour(np.clip(factor, 0.0, 1.0), vertex_rgba=vertex_rgba, **texture)


def primitive_colours(doc: GltfDocument, primitives) -> list[SurfaceColour | None]:
    """The SurfaceColour of each (mesh index, primitive index, vertex count) in `primitives`, or
    None for a primitive with neither a material nor COLOR_0, or whose material is malformed
    (with a warning). Images shared by several primitives are decoded once."""
    images: dict = {}
    out = []
    for mesh, primitive, n_vertices in primitives:
        try:
            out.append(_primitive_colour(doc, mesh, primitive, n_vertices, images))
        except (DriveFormatError, *MALFORMED) as exc:
            problem = str(exc) if isinstance(exc, DriveFormatError) else f"{doc.path}: mesh {mesh}: {exc}"
            warnings.warn(f"{problem}; using a neutral colour", stacklevel=2)
            out.append(None)
    return out
