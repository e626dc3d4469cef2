import pytest

from drive_core.errors import ShaderError
from drive_core.render.shader_loader import compute_shader, load_source


def write(tmp_path, name, text):
    (tmp_path / name).write_text(text)


def test_include_and_defines_are_expanded_with_line_directives(tmp_path):
    write(tmp_path, "lib.glsl", "float helper() { return 1.0; }\n")
    write(tmp_path, "main.comp", '#version 430\n#include "lib.glsl"\nvoid main() {}\n')
    src = load_source("main.comp", {"FOO": 3}, root=tmp_path)
    lines = src.text.splitlines()
    assert lines[0] == "#version 430"
    assert lines[1] == "#define FOO 3"
    assert "float helper() { return 1.0; }" in lines
    # after the include, numbering resumes at main.comp's line 3 (source 0)
    assert lines[lines.index("float helper() { return 1.0; }") + 1] == "#line 3 0"
    assert src.files == ["main.comp", "lib.glsl"]


def test_missing_version_cycle_and_missing_include_are_reported(tmp_path):
    write(tmp_path, "noversion.comp", "void main() {}\n")
    with pytest.raises(ShaderError, match="#version"):
        load_source("noversion.comp", root=tmp_path)
    write(tmp_path, "a.glsl", '#include "b.glsl"\n')
    write(tmp_path, "b.glsl", '#include "a.glsl"\n')
    write(tmp_path, "cyc.comp", '#version 430\n#include "a.glsl"\n')
    with pytest.raises(ShaderError, match="cycle"):
        load_source("cyc.comp", root=tmp_path)
    write(tmp_path, "miss.comp", '#version 430\n#include "nowhere.glsl"\n')
    with pytest.raises(ShaderError, match="nowhere.glsl"):
        load_source("miss.comp", root=tmp_path)


@pytest.mark.gl
def test_compile_error_names_the_included_file_and_line(gl_ctx, tmp_path):
    write(tmp_path, "broken.glsl", "float ok() { return 1.0; }\nfloat bad() { return undefined_name; }\n")
    write(tmp_path, "user.comp", '#version 430\nlayout(local_size_x = 1) in;\n#include "broken.glsl"\nvoid main() {}\n')
    with pytest.raises(ShaderError) as info:
        compute_shader(gl_ctx, "user.comp", root=tmp_path)
    message = str(info.value)
    assert "broken.glsl:2" in message
    assert "undefined_name" in message


@pytest.mark.gl
def test_shipped_shaders_compile_for_every_variant(gl_ctx):
    for coeffs in (1, 4, 9, 16):
        for bits in (16, 32):
            compute_shader(gl_ctx, "prepare.comp", {"SH_COEFFS": coeffs, "KEY_BITS": bits}).release()
