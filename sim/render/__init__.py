"""Renderer back-ends behind one small interface (base.Renderer); each back-end is one module in base.BACKENDS."""
