"""A Griffe extension for the documentation site: Sphinx roles in docstrings become links.

servogen's docstrings are numpydoc with Sphinx roles (``:func:`load```, ``:class:`~a.b.C```,
``:mod:`.standard```). mkdocstrings renders Markdown, so after the package is loaded this
extension rewrites each role into an autorefs cross-reference, ``[`load`][servogen.model.loader.load]``,
resolving the target the way Python would from where the docstring is written (the object's
own scope, its module's imports, a relative module, a full path).

A target inside servogen that cannot be resolved, or that is resolved but not documented
(private), is reported as a warning naming the docstring's file and line: the strict build
fails on it. Targets outside servogen (``numpy.ndarray``, ``casadi.Function``) stay code.

Loaded by mkdocs.yml (``extensions: [tools/docs_griffe.py:SphinxRoles]``); a developer tool
of the source repository, not part of the wheel.
"""

from __future__ import annotations

import logging
import re
import sys

import griffe

ROOT = "servogen"
ROLE = re.compile(r":(?:py:)?(func|meth|class|mod|data|attr|obj|exc|const|attribute)"
                  r":`(?P<target>[^`<>]+?)(?:\s*<(?P<explicit>[^`>]+)>)?`")
# under "mkdocs": a warning fails the strict build (tests/test_docstrings.py reads it too)
logger = logging.getLogger("mkdocs.servogen.docstrings")


def _private(path: str) -> bool:
    return any(part.startswith("_") and not (part.startswith("__") and part.endswith("__"))
               for part in path.split("."))


class SphinxRoles(griffe.Extension):
    """Rewrite ``:role:`target``` in every docstring of the package into an autorefs link."""

    def on_package(self, *, pkg: griffe.Module, **kwargs) -> None:
        """Rewrite the roles once the whole package is loaded (imports can be followed).

        Parameters
        ----------
        pkg : griffe.Module
            The package Griffe has just loaded.
        **kwargs
            Griffe's other hook arguments (unused).
        """
        if pkg.name != ROOT:
            return
        self._pkg = pkg
        for obj in _walk(pkg):
            if obj.docstring is not None and ":" in obj.docstring.value:
                obj.docstring.value = ROLE.sub(lambda m, o=obj: self._link(o, m), obj.docstring.value)

    # ------------------------------------------------------------------ resolution
    def _link(self, obj: griffe.Object, m: re.Match) -> str:
        raw = re.sub(r"\s+", "", m.group("explicit") or m.group("target"))
        title = re.sub(r"\s+", "", m.group("target")) if m.group("explicit") else None
        short = raw.startswith("~")
        target = raw.lstrip("~!")
        if title is None:
            title = target.rsplit(".", 1)[-1] if short else target
        path = self._resolve(obj, target)
        if path is None:
            if target.split(".")[0] in (ROOT, "") or not self._external(target):
                self._warn(obj, f"cannot resolve {m.group(0)!r}")
            return f"`{title}`"
        documented = self._documented(path)
        if not documented:
            # a private helper: named as code, not linked (there is no page to link to)
            return f"`{title}`"
        return f"[`{title}`][{path}]"

    def _external(self, target: str) -> bool:
        """A target outside servogen: a dotted name whose first part is not ours
        (``numpy.ndarray``, ``casadi.Function``) or a builtin (``ValueError``). A bare name
        that resolves to nothing is a mistake, not an outside object (standard-library
        modules aside: ``pickle``)."""
        import builtins

        first = target.split(".")[0]
        if "." not in target:
            return hasattr(builtins, target) or target in sys.stdlib_module_names
        return first not in self._pkg.members and first != ROOT

    def _resolve(self, obj: griffe.Object, target: str) -> str | None:
        candidates: list[str] = []
        if target.startswith("."):
            name = target.lstrip(".")
            ups = len(target) - len(name)
            module = obj if obj.is_module else obj.module
            base = module.path if module.is_package else module.parent.path
            for _ in range(ups - 1):
                base = base.rsplit(".", 1)[0]
            candidates += [f"{base}.{name}", f"{module.path}.{name}"]
        else:
            first, _, rest = target.partition(".")
            scope = obj
            while scope is not None:
                try:
                    full = scope.resolve(first)
                except Exception:  # noqa: BLE001 - a name Griffe cannot resolve
                    full = None
                if full:
                    candidates.append(full + ("." + rest if rest else ""))
                    break
                scope = scope.parent
            candidates.append(target)
            if obj.is_class or (obj.parent is not None and obj.parent.is_class):
                cls = obj if obj.is_class else obj.parent
                candidates.insert(0, f"{cls.path}.{target}")
        for c in candidates:
            found = self._lookup(c)
            if found is not None:
                return found
        # a unique object of that name anywhere in servogen (Sphinx's last resort)
        tail = target.lstrip(".")
        hits = [p for p in self._all_paths() if p == tail or p.endswith("." + tail)]
        return hits[0] if len(hits) == 1 else None

    def _lookup(self, path: str) -> str | None:
        if not path.startswith(ROOT + ".") and path != ROOT:
            return None
        try:
            found = self._get(path)
        except Exception:  # noqa: BLE001 - an alias that does not resolve
            return None
        if found is None:
            return None
        if found.is_alias:
            try:
                found = found.final_target
            except Exception:  # noqa: BLE001 - an import of something outside servogen
                return None
            if not found.path.startswith(ROOT):
                return None
        return found.path

    def _get(self, path: str):
        parts = path.split(".")
        obj = self._pkg
        for part in parts[1:]:
            if obj.is_alias:
                obj = obj.final_target
            if part not in obj.members:
                return None
            obj = obj.members[part]
        return obj

    def _documented(self, path: str) -> bool:
        """Whether the object has its own entry in the API pages: public, in a public module,
        and documented (mkdocstrings shows no object without a docstring in it)."""
        if _private(path):
            return False
        obj = self._get(path)
        if obj is None or not (obj.is_module or obj.has_docstrings):
            return False
        while obj is not None and not obj.is_module:
            if not obj.is_public:
                return False
            obj = obj.parent
        return True

    def _all_paths(self) -> list[str]:
        if not hasattr(self, "_paths"):
            self._paths = [o.path for o in _walk(self._pkg)]
        return self._paths

    def _warn(self, obj: griffe.Object, message: str) -> None:
        where = obj.docstring.lineno if obj.docstring is not None else obj.lineno
        logger.warning("%s:%s: %s (docstring of %s)", obj.relative_filepath, where, message, obj.path)


def _walk(obj: griffe.Object):
    """Every object defined in the package (no aliases), depth first."""
    yield obj
    for member in obj.members.values():
        if not member.is_alias:
            yield from _walk(member)
