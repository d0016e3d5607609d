"""Build the installable add-on zip: bimadapt_blender/ with the host client bundled beside it.

    python plugin/blender/make_zip.py [OUT.zip]     (default: out/bimadapt_blender.zip)

Install it in Blender (Edit > Preferences > Add-ons > Install...) and enable "bimadapt". The
client is copied from plugin/client/bimadapt_client.py at build time (one source, one module).
"""

import os
import sys
import zipfile

HERE = os.path.dirname(os.path.abspath(__file__))
PACKAGE = os.path.join(HERE, "bimadapt_blender")
CLIENT = os.path.normpath(os.path.join(HERE, "..", "client", "bimadapt_client.py"))


def build(out_zip):
    """Write the zip (entries under bimadapt_blender/, fixed timestamps); returns its path."""
    out_zip = os.path.abspath(out_zip)
    os.makedirs(os.path.dirname(out_zip), exist_ok=True)
    files = sorted(f for f in os.listdir(PACKAGE) if f.endswith(".py") and f != "bimadapt_client.py")
    tmp = out_zip + ".part"
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for name, src in [(f, os.path.join(PACKAGE, f)) for f in files] + [("bimadapt_client.py", CLIENT)]:
            info = zipfile.ZipInfo("bimadapt_blender/" + name, date_time=(2026, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            with open(src, "rb") as fh:
                z.writestr(info, fh.read())
    os.replace(tmp, out_zip)
    return out_zip


if __name__ == "__main__":
    root = os.path.normpath(os.path.join(HERE, "..", ".."))
    print(build(sys.argv[1] if len(sys.argv) > 1 else os.path.join(root, "out", "bimadapt_blender.zip")))
