"""The mechanisms the toolkit derives. Each module exposes ``MODEL``: a LagrangianModel."""
