"""Stage 1, declare: what the engineer writes. Turntable, fixture and station files (`documents`),
angle expressions with units (`expr`), YAML with line numbers (`yamlio`), the reserved symbols
(`symbols`) and the JSON Schemas of every file kind (`schema/`)."""
