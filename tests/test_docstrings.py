"""Meta-test (as python-control does): every public module, class, function and method of the
package has a docstring, its own or the one it overrides."""
import importlib
import inspect
import pkgutil

import delta_cosim


def public_objects():
    for info in pkgutil.walk_packages(delta_cosim.__path__, "delta_cosim."):
        if info.name.endswith("__main__"):
            continue
        module = importlib.import_module(info.name)
        yield info.name, module
        for name, obj in vars(module).items():
            if name.startswith("_") or getattr(obj, "__module__", None) != module.__name__:
                continue
            if inspect.isfunction(obj) or inspect.isclass(obj):
                yield f"{info.name}.{name}", obj
            if inspect.isclass(obj):
                for attr, value in vars(obj).items():
                    if not attr.startswith("_") and inspect.isfunction(value):
                        yield f"{info.name}.{name}.{attr}", getattr(obj, attr)


def test_every_public_object_is_documented():
    undocumented = [name for name, obj in public_objects() if not inspect.getdoc(obj)]
    assert not undocumented, "no docstring: " + ", ".join(undocumented)
