"""``pendulum-companion params``: gain sets and PND_* parameter files, offline and over MAVLink.

    pendulum-companion params validate FILE [--model FILE]
    pendulum-companion params convert IN OUT [--model FILE]
    pendulum-companion params upload FILE --connect CONN [--target-system N] [--model FILE]
    pendulum-companion params download --connect CONN [OUT] [--target-system N]

FILE/IN/OUT are our YAML gain sets (``.yaml``), MAVProxy / Mission Planner
``.parm`` files or QGroundControl ``.params`` files, told apart by their
extension.  ``upload`` validates the whole file before it sends anything,
sends PARAM_SET one by one, checks every echo, reports each parameter, and
puts back everything it changed if one set is refused (all or nothing).
While the damper is enabled a gain set is loaded with PND_ENABLE at 0 and
PND_ENABLE restored last, so no mix of old and new gains is ever flown.

Exit codes: 0 ok, 1 refused or failed on the link (nothing left changed),
2 bad file or arguments, 3 no companion on the link.
"""

from __future__ import annotations

import argparse
import sys

__all__ = ["register"]


def register(subparsers) -> None:
    p = subparsers.add_parser("params", help="validate, convert, upload and download gain/parameter files",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="params_command", metavar="ACTION", required=True)

    v = sub.add_parser("validate", help="check a gain set / parameter file (line-numbered errors)")
    v.add_argument("file", metavar="FILE")
    v.add_argument("--model", metavar="FILE", help="check stability on this model (default: the file's)")
    v.set_defaults(func=_validate)

    c = sub.add_parser("convert", help="convert between .yaml, .parm and .params")
    c.add_argument("input", metavar="IN")
    c.add_argument("output", metavar="OUT")
    c.add_argument("--model", metavar="FILE", help="check stability on this model (default: the file's)")
    c.set_defaults(func=_convert)

    u = sub.add_parser("upload", help="send a gain set / parameter file to the companion, all or nothing")
    u.add_argument("file", metavar="FILE")
    u.add_argument("--connect", required=True, metavar="CONN")
    u.add_argument("--target-system", type=int, metavar="N")
    u.add_argument("--model", metavar="FILE", help="check stability on this model before sending")
    u.add_argument("--timeout", type=float, default=10.0, metavar="S", help="wait this long for the companion")
    u.set_defaults(func=_upload)

    d = sub.add_parser("download", help="read the companion's PND_* parameters (to OUT or stdout as .parm)")
    d.add_argument("output", metavar="OUT", nargs="?")
    d.add_argument("--connect", required=True, metavar="CONN")
    d.add_argument("--target-system", type=int, metavar="N")
    d.add_argument("--model", metavar="FILE", help="model reference for a YAML output")
    d.add_argument("--timeout", type=float, default=10.0, metavar="S")
    d.set_defaults(func=_download)


def _err(text: str) -> None:
    print(f"pendulum-companion params: error: {text}", file=sys.stderr)


def _write(path, doc, **ids) -> bool:
    """Write ``doc`` to ``path`` (format from the extension); False after saying why on stderr."""
    from ..gains import GainSetError
    from ..paramfiles import ParamFileError, file_kind, write_param_file

    try:
        file_kind(path)
        write_param_file(path, doc, **ids)
    except (ParamFileError, GainSetError) as exc:
        _err(str(exc))
        return False
    except OSError as exc:
        _err(f"{path}: {exc.strerror or exc}")
        return False
    return True


def _model(args):
    from ..model import load_model

    return load_model(args.model) if getattr(args, "model", None) else None


def _read(path, args):
    from ..model import ModelError
    from ..paramfiles import ParamFileError, read_param_file

    try:
        return read_param_file(path, model=_model(args))
    except (ParamFileError, ModelError) as exc:
        _err(str(exc))
        return None


def _validate(args) -> int:
    doc = _read(args.file, args)
    if doc is None:
        return 2
    from ..paramfiles import GAIN_NAMES

    gains = "the gains stabilise the model" if all(n in doc.params for n in GAIN_NAMES) else "no complete gain set"
    print(f"{args.file}: ok ({doc.kind}, {len(doc.params)} parameters; {gains})")
    return 0


def _convert(args) -> int:
    doc = _read(args.input, args)
    if doc is None:
        return 2
    if not _write(args.output, doc):
        return 2
    print(f"wrote {args.output} ({len(doc.params)} parameters from {args.input})")
    return 0


def _plan(doc_params: dict, current: dict) -> list[tuple[str, float]]:
    """The PARAM_SETs to send, in order: gains bracketed by PND_ENABLE 0 ... restore while enabled."""
    from ..paramfiles import GAIN_NAMES
    from ..mavlink.paramclient import same_real32

    changes = [(n, v) for n, v in doc_params.items() if n != "PND_ENABLE" and not same_real32(current[n], v)]
    enable_now = current.get("PND_ENABLE", 0.0)
    enable_to = doc_params.get("PND_ENABLE", enable_now)
    gains_change = any(n in GAIN_NAMES for n, _ in changes)
    plan = []
    if gains_change and enable_now >= 0.5:
        plan.append(("PND_ENABLE", 0.0))
    plan += changes
    if (plan and plan[0][0] == "PND_ENABLE") or not same_real32(enable_to, enable_now):
        plan.append(("PND_ENABLE", enable_to))
    return plan


def _upload(args) -> int:
    from ..mavlink.link import LinkError
    from ..mavlink.paramclient import ParamClient

    doc = _read(args.file, args)
    if doc is None:
        return 2
    try:
        client = ParamClient(args.connect, target_system=args.target_system)
        client.connect(args.timeout)
    except LinkError as exc:
        _err(str(exc))
        return 3
    try:
        names = list(doc.params) + (["PND_ENABLE"] if "PND_ENABLE" not in doc.params else [])
        current = {}
        for n in names:
            v = client.read(n)
            if v is None:
                _err(f"the companion did not answer for {n}; nothing was changed")
                return 1
            current[n] = v
        plan = _plan(doc.params, current)
        if not plan:
            print(f"{args.file}: the companion already has all {len(doc.params)} values; nothing sent")
            return 0
        sent = []
        for name, value in plan:
            ok, echo, why = client.set(name, value)
            if ok:
                print(f"{name:<16} {current[name]:>12.6g} -> {value:<12.6g} ok")
                sent.append((name, value))
                continue
            got = "no echo" if echo is None else f"echo {echo:g}"
            print(f"{name:<16} {current[name]:>12.6g} -> {value:<12.6g} REFUSED ({got}{': ' + why if why else ''})")
            failed = _rollback(client, sent, current)
            _err(f"upload of {args.file} stopped at {name}; "
                 + ("every value sent before it was put back" if not failed
                    else f"could not put back {', '.join(failed)}: check the companion"))
            return 1
        print(f"uploaded {args.file}: {len(plan)} PARAM_SET(s) sent, every echo matched")
        return 0
    finally:
        client.close()


def _rollback(client, sent, current) -> list[str]:
    """Undo ``sent`` in reverse order (PND_ENABLE, set first, comes back last); returns what failed."""
    failed = []
    for name, _ in reversed(sent):
        ok, _, _ = client.set(name, current[name])
        print(f"{name:<16} restored {current[name]:g}" + ("" if ok else " FAILED"))
        if not ok:
            failed.append(name)
    return failed


def _download(args) -> int:
    from ..mavlink.link import LinkError
    from ..mavlink.paramclient import ParamClient
    from ..paramfiles import ParamDocument, format_parm

    try:
        client = ParamClient(args.connect, target_system=args.target_system)
        client.connect(args.timeout)
        params = client.fetch_all()
    except LinkError as exc:
        _err(str(exc))
        return 3
    finally:
        try:
            client.close()
        except Exception:
            pass
    import numpy as np

    params = {n: float(str(np.float32(v))) for n, v in params.items()}  # shortest text of the float32 value
    meta = {"description": f"downloaded from system {client.target_system} component {client.target_component}"}
    if args.model:
        from ..gains import model_file_for

        meta["model"] = model_file_for(args.model)
    if args.output is None:
        sys.stdout.write(format_parm(params, meta))
        return 0
    doc = ParamDocument("parm", params, {}, meta, None, args.output)
    if not _write(args.output, doc, vehicle_id=client.target_system, component_id=client.target_component):
        return 2
    print(f"wrote {args.output} ({len(params)} parameters)")
    return 0
