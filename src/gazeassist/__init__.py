"""gazeassist: gaze-enhanced shared control of assistive robot arms.

Layers (see DESIGN.md): ``base`` (types, camera, errors) <- ``io``/``live`` <- ``events``
<- ``labeling`` <- ``intent`` <- ``analysis`` <- ``assist``; ``sim``, ``study``, ``report``
and ``cli`` compose them.
"""

__version__ = "0.1.0"
