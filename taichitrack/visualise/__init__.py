"""Seeing a tracking result: the posture drawn over the camera frames (``render``), joint
angles over time (``plot``) and a one-page HTML report (``report``).

- :mod:`.runs` loads what is drawn (tracking results, a compared run, the ground truth);
- :mod:`.draw` projects and draws one posture; :mod:`.panels` composes whole frames;
- :mod:`.sinks` writes videos and PNG folders atomically; :mod:`.video` renders a session;
- :mod:`.plots` makes the matplotlib figures; :mod:`.report` builds the HTML page.
"""
