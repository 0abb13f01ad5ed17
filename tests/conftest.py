"""Shared fixtures: the one GL context, and a clean GL error state around GL tests."""

import pytest


@pytest.fixture(scope="session")
def gl_context():
    """The process's moderngl context (pom_gl.get_context), created once."""
    from pom_gl import get_context

    return get_context()


@pytest.fixture
def gl_ctx(gl_context):
    """The context, asserting ``ctx.error == "GL_NO_ERROR"`` before and after the test."""
    assert gl_context.error == "GL_NO_ERROR", "GL error left by an earlier test"
    yield gl_context
    assert gl_context.error == "GL_NO_ERROR", "the test left a GL error"
