"""KUKA KRL: the language model shared by the post-processor and the checker.

``krl.lark`` is the grammar (one logical line), ``syntax`` parses a file with it and matches the
blocks, ``model`` turns the trees into declarations, statements and motions, ``check`` resolves
names across a tree and runs the semantic checks, ``language`` holds the language facts.
"""
