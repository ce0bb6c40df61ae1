"""The Remanu engine: scan -> cloud -> nominal -> defect -> layers -> beads -> robot -> post.

Pure Python over numpy arrays and small frozen dataclasses; nothing here imports FreeCAD.
"""
