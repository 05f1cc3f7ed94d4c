"""The framebuffer memories: colour, z and stencil (framebuffer) and the accumulation buffer."""
