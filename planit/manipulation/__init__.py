"""Manipulation: where a robot may carry a knife or a glass of water near people.

The paper's second application (its supplementary material; conventions in
``PLANIT_MODEL.md``, "Manipulation extension"): preferences over a carried
object's position and orientation relative to the people and objects of a
scene, learned per pair of attributes (held attribute, target attribute).
"""
