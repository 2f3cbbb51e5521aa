"""Every use of pyrender's private names, in one place, checked against the pyrender versions
this project has been tested with (in the manner of pyrender's own ``platforms/``, which keeps
each OpenGL platform behind one interface).

The renderer (:mod:`stimuli.rendering.render`) needs five things pyrender does not offer publicly:

- its own shaders, with constants of its own (:func:`use_shaders`: the renderer's ``_program_cache``);
- reading back only the colour buffer, as OpenGL holds it (:func:`read_color_only`: stands in
  for ``Renderer._read_main_framebuffer``, which also reads and linearises depth, and copies a
  buffer that is not multisampled once more before reading it);
- rewriting a primitive's vertex buffer in place each frame (:func:`upload_vertices`: the
  primitive's ``_vaid`` and ``_buffers``; pyrender uploads a mesh only once);
- a chosen MSAA sample count (:func:`render_with_msaa`: pyrender hard-codes 4 in the first
  render's ``glRenderbufferStorageMultisample``);
- freeing the GL objects without terminating the process-wide EGL display
  (:func:`release`: the renderer's ``_platform`` and ``_renderer``).

:func:`check` verifies that the installed pyrender has every name used here and warns once when
its version is not one of :data:`TESTED`.
"""

from __future__ import annotations

import logging
import types

import numpy as np

log = logging.getLogger(__name__)

#: pyrender versions whose private names this module has been checked against.
TESTED = ("0.1.45", "0.2.2")
_checked = False
_RETIRED_PLATFORMS: list = []  # EGL platforms kept alive: their __del__ would terminate the shared display


class RendererVersionError(RuntimeError):
    """The installed pyrender lacks a private name the renderer relies on."""


def check() -> None:
    """Raise :class:`RendererVersionError` if pyrender lacks a name used here; warn (once) for an untested version."""
    global _checked
    if _checked:
        return
    import pyrender
    import pyrender.renderer
    import pyrender.shader_program

    missing = [name for obj, name in ((pyrender.renderer.Renderer, "_read_main_framebuffer"),
                                      (pyrender.renderer, "glRenderbufferStorageMultisample"),
                                      (pyrender.shader_program, "ShaderProgramCache"),
                                      (pyrender.OffscreenRenderer, "delete")) if not hasattr(obj, name)]
    if missing:
        raise RendererVersionError(f"pyrender {pyrender.__version__} lacks {', '.join(missing)}, which "
                                   "stimuli.rendering.pyrender_adapter uses; install a tested version "
                                   f"({', '.join(TESTED)})")
    if pyrender.__version__ not in TESTED:
        log.warning("pyrender %s has not been tested with this renderer (tested: %s)", pyrender.__version__,
                    ", ".join(TESTED))
    _checked = True


def use_shaders(renderer, shader_dir: str, constants: dict[str, str] | None = None) -> None:
    """Make an ``OffscreenRenderer`` compile its shaders from ``shader_dir`` (``mesh.vert``,
    ``mesh.frag``), with each name in ``constants`` replaced by its GLSL text. That is how
    pyrender applies its own defines (a plain text substitution, after its own), so a name must
    occur in the shader only where its text belongs and must not contain one of pyrender's."""
    import pyrender.shader_program

    extra = dict(constants or {})

    class _Cache(pyrender.shader_program.ShaderProgramCache):
        def get_program(self, vertex_shader, fragment_shader, geometry_shader=None, defines=None):
            return super().get_program(vertex_shader, fragment_shader, geometry_shader, {**(defines or {}), **extra})

    renderer._renderer._program_cache = _Cache(shader_dir=shader_dir)


def read_color_only(renderer) -> None:
    """Make ``renderer.render`` read the colour buffer only, as OpenGL holds it: returns
    ((height, width, 4) uint8 RGBA with its rows bottom to top, None). A multisampled buffer is
    resolved first; one that is not is read as it is (pyrender always blits it to a second
    framebuffer first, a copy of every pixel)."""
    renderer._renderer._read_main_framebuffer = types.MethodType(_read_color, renderer._renderer)


def _read_color(renderer, scene, flags):
    from OpenGL.GL import (
        GL_COLOR_BUFFER_BIT,
        GL_DRAW_FRAMEBUFFER,
        GL_LINEAR,
        GL_READ_FRAMEBUFFER,
        GL_RGBA,
        GL_UNSIGNED_BYTE,
        glBindFramebuffer,
        glBlitFramebuffer,
        glReadPixels,
    )

    width, height = renderer._main_fb_dims
    glBindFramebuffer(GL_READ_FRAMEBUFFER, renderer._main_fb_ms)
    if getattr(renderer, "_msaa_samples", 4):
        glBindFramebuffer(GL_DRAW_FRAMEBUFFER, renderer._main_fb)
        glBlitFramebuffer(0, 0, width, height, 0, 0, width, height, GL_COLOR_BUFFER_BIT, GL_LINEAR)
        glBindFramebuffer(GL_READ_FRAMEBUFFER, renderer._main_fb)
    buf = glReadPixels(0, 0, width, height, GL_RGBA, GL_UNSIGNED_BYTE)
    return np.frombuffer(buf, dtype=np.uint8).reshape(height, width, 4), None


def make_current(renderer) -> None:
    renderer._platform.make_current()


def upload_vertices(prim, data: np.ndarray) -> None:
    """This frame's interleaved vertex data (position, normal, texcoord_0, colour_0 as pyrender lays
    them out) into the primitive's GPU buffer; before the first render pyrender uploads it itself."""
    if prim._vaid is None:
        prim.positions, prim.normals = data[:, :3].copy(), data[:, 3:6].copy()
        return
    from OpenGL.GL import GL_ARRAY_BUFFER, GL_DYNAMIC_DRAW, glBindBuffer, glBufferData

    glBindBuffer(GL_ARRAY_BUFFER, prim._buffers[0])
    glBufferData(GL_ARRAY_BUFFER, data.nbytes, data, GL_DYNAMIC_DRAW)
    glBindBuffer(GL_ARRAY_BUFFER, 0)


def render_with_msaa(renderer, scene, samples: int) -> np.ndarray:
    """The first render (which creates pyrender's framebuffer) with ``samples`` MSAA samples
    instead of pyrender's fixed 4; later renders reuse that framebuffer."""
    import pyrender.renderer as pr

    original = pr.glRenderbufferStorageMultisample
    pr.glRenderbufferStorageMultisample = lambda target, _samples, *rest: original(target, samples, *rest)
    renderer._renderer._msaa_samples = samples  # read by _read_color
    try:
        return renderer.render(scene)[0]
    finally:
        pr.glRenderbufferStorageMultisample = original


def release(renderer) -> None:
    """Free a renderer's GL objects. An EGL context itself is left to process exit: pyrender's
    ``delete`` calls ``eglTerminate`` on the process-wide EGL display, which would break every
    other renderer in the process."""
    platform = getattr(renderer, "_platform", None)
    if platform is None:
        return
    if type(platform).__name__ != "EGLPlatform":
        renderer.delete()
        return
    platform.make_current()
    renderer._renderer.delete()
    _RETIRED_PLATFORMS.append(platform)
    renderer._platform = None
