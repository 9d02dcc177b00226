"""The 3-D view: the arm on a viser web page (live run, web pendant, trace replay) and offscreen
video of a trace. Entry points: :class:`controller.view.live.LiveView`,
:mod:`controller.view.web_pendant`, :mod:`controller.view.replay`, :mod:`controller.view.video`.
viser is imported only when a view is opened."""
