"""``make bench``: figures, not pass/fail. Goals are printed next to what was measured.

catalog   the catalog stage over a synthetic GSO root
render    the paper's setting vs the fast profile at 1080x720 (time and PSNR against a reference)
workers   the render pool: workers vs threads, persistent workers, RSS growth
damage    seconds per damaged model, first-try success
drops     every damage preset on the sample pack's variants: success by size class
look      board bakes and texture painting
envmap    a large environment map in one worker
rooms     the authored env maps: samples against time and quality
"""

from .catalog import bench_catalog
from .common import _bench_spec
from .damage import bench_damage
from .envmap import bench_envmap
from .evaluate import bench_evaluate
from .look import bench_look
from .render import bench_render
from .workers import bench_farm

__all__ = ["bench_catalog", "bench_damage", "bench_envmap", "bench_evaluate", "bench_farm", "bench_look", "bench_render", "_bench_spec"]
