"""Reading and writing the wire formats of docs/formats.md (dicts and files <-> core dataclasses).

One module per document: `*_to_dict` / `*_from_dict` convert, `write_*` / `read_*` do so with
files. Every writer takes the path first, then the document or the object written:
`write_camera(path, doc)`, `write_robot(path, model)`, `export_camera(path, camera, kind)`,
`export_stereo_opencv_yaml(path, rig)`. The result documents the command line writes and the
API serves live here too (`handeye_format`, `integration_format`, `verification_format`), so
that both give the same keys.

What enters is checked here, at the boundary: every reader runs the plausibility checks of
`checks` (joint limits, lengths, rigid transforms, positive weights, unique ids) in one pass,
the first failure reported; `images` refuses an image above the pixel limit by its header;
`_document.check_output_path` is what every command with --out calls before any work.
"""
