def render_core(*a, **k):
    raise NotImplementedError
