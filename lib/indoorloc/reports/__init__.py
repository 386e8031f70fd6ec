"""The analysis notebook of ``indoorloc report`` and the function that runs it on a log.

:func:`write_report` executes ``analysis.md`` (MyST Markdown, shipped with the package;
its analysis is :mod:`indoorloc.report`) with papermill and writes it as one
self-contained HTML file. This module imports only what starts the notebook's kernel and
reads the log: the analysis stack (the estimators, scipy) is imported in the kernel,
which runs it, and not also in the process that waits for it.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from ..logs import read_log

__all__ = ["KERNEL_ARGUMENTS", "NOTEBOOK", "write_report"]

NOTEBOOK = Path(__file__).parent / "analysis.md"
"""The analysis notebook (MyST Markdown, one ``parameters`` cell: ``log_dir``)."""


KERNEL_ARGUMENTS = ("--IPKernelApp.log_level=CRITICAL",)
"""Extra command-line arguments of the kernel :func:`write_report` starts. The kernel's
own log is about its sockets and its shutdown (jupyter_client interrupts a kernel before
it asks it to shut down, and a kernel caught inside a message handler then logs
"KeyboardInterrupt caught in kernel" on stderr): nothing the report's reader can act on.
Errors in the analysis itself come back as cell errors, which papermill raises."""


def _local_kernel_config(tmp: Path):
    """Kernel settings for :func:`write_report`: talk to the kernel over IPC sockets.

    The kernel runs on this machine only, so Unix-domain sockets in the private
    temporary directory (absolute paths: the kernel runs in another working directory)
    serve as well as TCP on localhost; ipykernel warns on stderr about any TCP kernel
    without CurveZMQ keys ("running over TCP without encryption"), and over IPC there
    is nothing to warn about and no port that another user could reach.
    """
    from traitlets.config import Config

    return Config({"KernelManager": {"transport": "ipc", "ip": str(tmp / "kernel")}})


def write_report(log_dir: str | Path, out: str | Path, timeout_s: int = 600) -> Path:
    """Validate ``log_dir``, execute the analysis notebook on it, write ``out`` (HTML).

    The log is read (and so checked, as by ``indoorloc validate``) before anything runs;
    a bad log raises :class:`~indoorloc.logs.LogFormatError`. Figures are embedded in the
    HTML as data URIs and the page loads nothing from the network.
    """
    import jupytext
    import nbformat
    import papermill
    from nbconvert import HTMLExporter

    log_dir = Path(log_dir).resolve()
    read_log(log_dir)
    out = Path(out)
    nb = jupytext.read(NOTEBOOK)
    with tempfile.TemporaryDirectory() as tmp:
        src, done = Path(tmp) / "analysis.ipynb", Path(tmp) / "executed.ipynb"
        nbformat.write(nb, src)
        papermill.execute_notebook(
            str(src),
            str(done),
            parameters={"log_dir": str(log_dir)},
            kernel_name="python3",
            progress_bar=False,
            log_output=False,
            execution_timeout=timeout_s,
            cwd=tmp,
            config=_local_kernel_config(Path(tmp)),
            extra_arguments=list(KERNEL_ARGUMENTS),
        )
        executed = nbformat.read(done, as_version=4)
    exporter = HTMLExporter(template_name="lab", embed_images=True, exclude_input=True)
    exporter.mathjax_url = exporter.require_js_url = ""  # nothing from a CDN
    html, _ = exporter.from_notebook_node(executed)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(html, encoding="utf-8")
    return out
