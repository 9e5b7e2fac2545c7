"""Seeing a retarget: panels of posed characters with their penetrating vertices in red.

``scene`` poses the characters and marks penetration with the Pen metric's own test
(Decision 5); ``raster`` draws them offscreen (moderngl on EGL, no display needed);
``video`` writes MP4, GIF and PNG; ``viewer`` writes and serves a three.js page.
"""
