"""Safe YAML reading that keeps line numbers, for error messages that point at a line.

Only plain YAML data is accepted: mappings with string keys, sequences, and the safe
scalar types. Duplicate keys, aliases, custom tags and very deep nesting are refused
(PyYAML would silently keep the last duplicate, expand alias bombs, or recurse).
"""
from __future__ import annotations

from pathlib import Path

import yaml

from auvplan.config.errors import ConfigError

#: Largest configuration file accepted, in bytes (a vehicle or mission is a few hundred).
MAX_FILE_BYTES = 1_000_000
#: Deepest nesting accepted (a mission nests 3 levels; 20 leaves plenty of room).
MAX_DEPTH = 20

_SAFE_TAGS = {
    "tag:yaml.org,2002:null", "tag:yaml.org,2002:bool", "tag:yaml.org,2002:int",
    "tag:yaml.org,2002:float", "tag:yaml.org,2002:str",
}
_MAP_TAG = "tag:yaml.org,2002:map"
_SEQ_TAG = "tag:yaml.org,2002:seq"


class Document:
    """A parsed YAML document: the data and the line of every key path.

    Attributes
    ----------
    data : object
        The plain Python data (dict, list, str, int, float, bool, None).
    lines : dict[tuple, int]
        1-based line number of each key path, e.g. ``("vehicle", "mass")``.
    file : str
        The name used in error messages.
    """

    def __init__(self, data, lines, file):
        self.data, self.lines, self.file = data, lines, file

    def line(self, path: tuple) -> int | None:
        """Line of ``path`` or, failing that, of its nearest ancestor."""
        path = tuple(path)
        while path:
            if path in self.lines:
                return self.lines[path]
            path = path[:-1]
        return self.lines.get((), None)


def read_text(path: Path) -> str:
    """Read a configuration file as UTF-8 text, with one-line errors."""
    file = str(path)
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise ConfigError("file does not exist", file=file) from None
    except OSError as exc:
        raise ConfigError(f"cannot read file ({exc.strerror})", file=file) from None
    if path.is_dir():
        raise ConfigError("is a directory, not a YAML file", file=file)
    if size > MAX_FILE_BYTES:
        raise ConfigError(f"file is {size} bytes, larger than the {MAX_FILE_BYTES} accepted",
                          file=file)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"cannot read file ({exc.strerror})", file=file) from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise ConfigError(f"not valid UTF-8 (byte 0x{raw[exc.start]:02x})", file=file,
                          line=line) from None


def parse(text: str, file: str) -> Document:
    """Parse YAML text into a :class:`Document`.

    Raises
    ------
    ConfigError
        On syntax errors, several documents, duplicate keys, aliases, unsafe tags or
        nesting deeper than :data:`MAX_DEPTH`.
    """
    if len(text.encode("utf-8", "surrogatepass")) > MAX_FILE_BYTES:
        raise ConfigError(f"larger than the {MAX_FILE_BYTES} bytes accepted", file=file)
    _check_events(text, file)
    try:
        nodes = list(yaml.compose_all(text, Loader=yaml.SafeLoader))
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else None
        problem = exc.problem or exc.context or "invalid YAML"
        if "\t" in problem or "'\\t'" in problem or "tab" in problem:
            problem = "tab characters cannot indent YAML (use spaces)"
        raise ConfigError(f"YAML syntax error: {problem}", file=file, line=line) from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"YAML error: {exc}", file=file) from None
    except RecursionError:
        raise ConfigError(f"nested deeper than {MAX_DEPTH} levels", file=file) from None
    if len(nodes) > 1:
        raise ConfigError("several YAML documents in one file", file=file,
                          line=nodes[1].start_mark.line + 1)
    lines: dict[tuple, int] = {}
    if not nodes or nodes[0] is None:
        return Document(None, lines, file)
    root = nodes[0]
    lines[()] = root.start_mark.line + 1
    data = _convert(root, (), lines, file, set(), 0, yaml.SafeLoader(""))
    return Document(data, lines, file)


def _check_events(text: str, file: str):
    """Refuse aliases and deep nesting from the (iterative) event stream, before the
    (recursive) composer sees them.
    """
    depth = 0
    try:
        for event in yaml.parse(text, Loader=yaml.SafeLoader):
            if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
                depth += 1
                if depth > MAX_DEPTH:
                    raise ConfigError(f"nested deeper than {MAX_DEPTH} levels", file=file,
                                      line=event.start_mark.line + 1)
            elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
                depth -= 1
            elif isinstance(event, yaml.AliasEvent):
                raise ConfigError("YAML aliases (*name) are not accepted", file=file,
                                  line=event.start_mark.line + 1)
    except yaml.YAMLError:
        return  # the composer reports syntax errors with their context


def load(path: Path) -> Document:
    """Read and parse a YAML file."""
    return parse(read_text(path), str(path))


def _dotted(path: tuple) -> str:
    return ".".join(str(p) for p in path) or "(top level)"


def _convert(node, path, lines, file, seen, depth, constructor):
    if depth > MAX_DEPTH:
        raise ConfigError(f"nested deeper than {MAX_DEPTH} levels", file=file,
                          key=_dotted(path), line=node.start_mark.line + 1)
    if id(node) in seen:
        raise ConfigError("YAML aliases (*name) are not accepted", file=file,
                          key=_dotted(path), line=node.start_mark.line + 1)
    line = node.start_mark.line + 1
    seen.add(id(node))
    if isinstance(node, yaml.ScalarNode):
        if node.tag not in _SAFE_TAGS:
            raise ConfigError(f"YAML tag {node.tag!r} is not accepted", file=file,
                              key=_dotted(path), line=line)
        try:
            return constructor.construct_object(node)
        except (yaml.YAMLError, ValueError, OverflowError) as exc:
            raise ConfigError(f"cannot read value ({exc})", file=file, key=_dotted(path),
                              line=line) from None
    if isinstance(node, yaml.SequenceNode):
        if node.tag != _SEQ_TAG:
            raise ConfigError(f"YAML tag {node.tag!r} is not accepted", file=file,
                              key=_dotted(path), line=line)
        out = []
        for i, item in enumerate(node.value):
            lines[path + (i,)] = item.start_mark.line + 1
            out.append(_convert(item, path + (i,), lines, file, seen, depth + 1, constructor))
        return out
    if isinstance(node, yaml.MappingNode):
        if node.tag != _MAP_TAG:
            raise ConfigError(f"YAML tag {node.tag!r} is not accepted", file=file,
                              key=_dotted(path), line=line)
        out = {}
        for knode, vnode in node.value:
            kline = knode.start_mark.line + 1
            if not isinstance(knode, yaml.ScalarNode) or knode.tag == "tag:yaml.org,2002:merge":
                raise ConfigError("keys must be plain names (no merge keys or complex keys)",
                                  file=file, key=_dotted(path), line=kline)
            key = _convert(knode, path, lines, file, seen, depth + 1, constructor)
            if not isinstance(key, str):
                raise ConfigError(f"key {key!r} is not a name", file=file, key=_dotted(path),
                                  line=kline)
            if key in out:
                raise ConfigError(f"duplicate key (first at line {lines[path + (key,)]})",
                                  file=file, key=_dotted(path + (key,)), line=kline)
            lines[path + (key,)] = kline
            out[key] = _convert(vnode, path + (key,), lines, file, seen, depth + 1, constructor)
        return out
    raise ConfigError("unsupported YAML node", file=file, key=_dotted(path), line=line)
