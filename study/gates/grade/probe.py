"""The NaN probe: the method under test wrapped so that NaN or Inf results become
something a second render shows."""

from __future__ import annotations

from pathlib import Path

PROBE_TEMPLATE = """\
// NaN probe of pom-study grade (generated): the method under test, with NaN or Inf
// results turned into something visible, so that a second render shows where they were.
#define parallax gradeUserParallax
#define shadow gradeUserShadow
#include "{name}"
#undef parallax
#undef shadow

vec3 parallax(vec2 uv, vec3 viewTS, float depthScale{entry_param}) {{
    vec3 hit = gradeUserParallax(uv, viewTS, depthScale{entry_arg});
    if (any(isnan(hit)) || any(isinf(hit))) return vec3(uv, 0.0);
    return hit;
}}

float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) {{
    float v = gradeUserShadow(uv, depth, lightTS, depthScale);
    if (isnan(v) || isinf(v)) return 0.5;
    return v;
}}
"""


def write_probe(method_path: Path, folder: Path) -> Path | None:
    """The probe wrapper of a method file, or None where its name cannot be included.

    A method file may include only files of its own folder (or built-ins), so the probe is
    written beside a copy of the method's files in ``folder``: the method file and every
    file it includes from its folder, at the same paths relative to that folder."""
    import pom_gl
    from pom_gl.glsl import load_user, method_tree

    src = load_user(method_path)
    if '"' in src.path.name:
        return None
    copy = folder / "method"
    copied = set()
    for f, _ in method_tree(src):
        if f.builtin or f.path is None:
            continue
        rel = f.path.relative_to(src.root)
        (copy / rel).parent.mkdir(parents=True, exist_ok=True)
        (copy / rel).write_text(f.text, encoding="utf-8", newline="")
        copied.add(rel.as_posix())
    probe = "nan_probe.glsl"
    while probe in copied:
        probe = "_" + probe
    path = copy / probe
    # the probe keeps the method's interface: with side entry (docs/methods.md) or without
    side = pom_gl.method_info(method_path).side_entry
    path.write_text(PROBE_TEMPLATE.format(
        name=src.path.name, entry_param=", float entryDepth" if side else "",
        entry_arg=", entryDepth" if side else ""), encoding="utf-8")
    return path
