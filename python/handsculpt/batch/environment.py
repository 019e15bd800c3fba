# TEMPORARY STUB (not committed): helper-26 writes the real module.
import os, sys
METADATA_KEY = "handsculpt-environment"
def clean_bpy_path():
    if "bpy" not in sys.modules:
        sys.path[:] = [p for p in sys.path if not os.path.isfile(os.path.join(p, "bpy", "__init__.py"))]
def environment():
    clean_bpy_path()
    import bpy, handsculpt, platform
    return {"handsculpt": handsculpt.__version__, "bpy": bpy.app.version_string, "python": platform.python_version()}
def check_environment(expected):
    return environment()
def check_workers(client, mine=None, wait=30.0):
    client.wait_for_workers(1, timeout=wait)
    return client.run(environment)
def check_storage(client, folders, inputs):
    pass
