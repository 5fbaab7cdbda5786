"""Commands this package adds to ``cosim``: ``cosim plc serve``."""

from __future__ import annotations

import signal
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

if TYPE_CHECKING:
    from plc_emulator.host import SoftPlc

plc_app = typer.Typer(
    help="The soft-PLC emulator (S7 and OPC UA servers over a scan-cycle runtime).", no_args_is_help=True
)


@plc_app.command("serve")
def serve(
    config: Annotated[Path, typer.Argument(help="PLC YAML, e.g. plc_emulator/programs/psm.yaml")],
    s7: Annotated[
        str, typer.Option("--s7", help="HOST:PORT of the S7 server ('' for none)")
    ] = "127.0.0.1:1102",
    opcua: Annotated[str, typer.Option("--opcua", help="opc.tcp://HOST:PORT of the OPC UA server")] = "",
    clock: Annotated[
        str, typer.Option("--clock", help="override the YAML's clock: virtual or realtime")
    ] = "",
    stop: Annotated[bool, typer.Option("--stop", help="start in STOP (a client starts the CPU)")] = False,
    security: Annotated[str, typer.Option("--security", help="OPC UA: auto, none or sign_encrypt")] = "auto",
    duration_s: Annotated[
        float, typer.Option("--duration", help="serve this long (s); 0: until Ctrl-C")
    ] = 0.0,
) -> None:
    """Serve a soft-PLC: S7 on 127.0.0.1:1102 by default, OPC UA when --opcua is given."""
    from plc_emulator.errors import PlcError
    from plc_emulator.host import ServeOptions, SoftPlc

    if clock not in ("", "virtual", "realtime") or security not in ("auto", "none", "sign_encrypt"):
        raise typer.BadParameter("--clock is virtual or realtime; --security is auto, none or sign_encrypt")
    options = ServeOptions(
        s7=s7 or None,
        opcua=opcua or None,
        clock=(clock or None),  # type: ignore[arg-type]
        run=not stop,
        security=security,
    )  # type: ignore[arg-type]
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    try:
        plc = SoftPlc(config, options).start()
    except PlcError as exc:
        typer.secho(f"error: {exc}", err=True, fg=typer.colors.RED)
        raise typer.Exit(1) from exc
    rt = plc.runtime
    _print_endpoints(plc)
    try:
        done.wait(duration_s if duration_s > 0 else None)
    except KeyboardInterrupt:
        pass
    finally:
        plc.close()
        typer.echo(
            f"stopped after {rt.cycle_count} cycles, {rt.overruns} overruns, "
            f"max scan {rt.max_cycle_s * 1e6:.0f} us; {rt.last_diagnostic()}"
        )


def _print_endpoints(plc: SoftPlc) -> None:
    """What a client needs to reach a started soft-PLC, and a warning where S7 is open beyond loopback."""
    from plc_emulator.servers.s7 import host_is_loopback

    rt = plc.runtime
    typer.echo(
        f"soft-PLC '{rt.config.name}' ({rt.clock} clock, cycle {rt.cycle_time_s * 1e3:g} ms) {rt.state.name}"
    )
    if plc.s7_address:
        typer.echo(f"  S7      {plc.s7_address[0]}:{plc.s7_address[1]} (rack 0, slot 1)")
        if not host_is_loopback(plc.s7_address[0]):
            typer.secho(
                f"warning: S7 has no authentication: anyone who reaches {plc.s7_address[0]}:"
                f"{plc.s7_address[1]} can read and write this PLC and start or stop it",
                err=True,
                fg=typer.colors.YELLOW,
            )
    if plc.opcua_endpoint:
        secured = "no security"
        if plc.opcua and plc.opcua.secure:
            trust = (
                "trust list"
                if plc.opcua.trust_list_active
                else f"any client certificate; trust list: {plc.opcua.pki_dir}/trusted"
            )
            secured = f"Basic256Sha256 SignAndEncrypt, user and password, {trust}"
        typer.echo(f"  OPC UA  {plc.opcua_endpoint} ({secured})")


@plc_app.command("status")
def status(
    config: Annotated[
        Path, typer.Argument(help="the PLC's YAML (its tag table), e.g. plc_emulator/programs/psm.yaml")
    ],
    s7: Annotated[
        str, typer.Option("--s7", help="HOST:PORT of the PLC (real or emulated)")
    ] = "127.0.0.1:1102",
    tag: Annotated[list[str] | None, typer.Option("--tag", help="a tag to read (repeatable)")] = None,
) -> None:
    """Read a PLC's CPU state over S7 (SZL 0x0424) and, by name, some of its tags."""
    import snap7

    from plc_emulator.config import load_config
    from plc_emulator.errors import PlcError
    from plc_emulator.host import split_host_port
    from plc_emulator.image import TagDef, make_codec
    from plc_emulator.servers.s7 import cpu_state_from_szl

    try:
        tags = {t.name: t for t in load_config(config).tags}
        host, port = split_host_port(s7)
        unknown = [n for n in tag or [] if n not in tags]
        if unknown:
            raise PlcError(f"{config}: no tag(s) {', '.join(unknown)} in the tag table")
    except PlcError as exc:
        typer.secho(f"error: {exc}", err=True, fg=typer.colors.RED)
        raise typer.Exit(1) from exc
    client = snap7.Client()
    try:
        client.connect(host, 0, 1, port)
    except Exception as exc:  # snap7 raises several kinds; all mean "nobody answers there"
        typer.secho(f"error: no S7 PLC answers on {host}:{port} ({exc})", err=True, fg=typer.colors.RED)
        raise typer.Exit(1) from exc
    areas = {
        "I": snap7.type.Area.PE,
        "Q": snap7.type.Area.PA,
        "M": snap7.type.Area.MK,
        "DB": snap7.type.Area.DB,
    }
    try:
        typer.echo(f"{host}:{port}  CPU {cpu_state_from_szl(bytes(client.read_szl(0x0424, 0).Data))}")
        for name in tag or []:
            t = tags[name]
            buf = client.read_area(areas[t.area], t.db, t.offset, t.size)
            value = make_codec(TagDef(**{**t.__dict__, "offset": 0}), buf)[0]()
            typer.echo(f"  {name:24s} {t.address:22s} {value}{' ' + t.unit if t.unit else ''}")
    finally:
        client.disconnect()


def register(app: typer.Typer) -> None:
    """Add ``cosim plc ...`` to the ``cosim`` app."""
    app.add_typer(plc_app, name="plc")
