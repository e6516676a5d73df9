"""GDAL's in-process viewshed, driven line by line by benches/gdal_viewshed.rs.

Commands on stdin, one per line; one answer line on stdout each:
  load <dem path>                      -> "ok <gdal version>"
  run <x> <y> <height> <max metres> <out path|->
                                       -> "<ns>" (the ViewshedGenerate call alone)
With an out path, the visibility codes over the whole DEM (1 visible, 0 hidden, 2 beyond range,
3 outside GDAL's output window) are written there as raw row-major u8.
"""

import sys
import time

import numpy as np
from osgeo import gdal

gdal.UseExceptions()
band = None
size = None
geo = None

for line in sys.stdin:
    words = line.split()
    if not words:
        continue
    if words[0] == "load":
        ds = gdal.Open(words[1])
        band = ds.GetRasterBand(1)
        size = (ds.RasterYSize, ds.RasterXSize)
        geo = ds.GetGeoTransform()
        print("ok", gdal.__version__, flush=True)
    elif words[0] == "run":
        x, y, height, max_distance = (float(w) for w in words[1:5])
        t0 = time.perf_counter_ns()
        out = gdal.ViewshedGenerate(
            band, "MEM", "", [], x, y, height, 0.0, 1, 0, 2, 255, 0.0, gdal.GVM_Edge, max_distance
        )
        dt = time.perf_counter_ns() - t0
        if words[5] != "-":
            codes = np.full(size, 3, dtype=np.uint8)
            og = out.GetGeoTransform()
            col0 = int(round((og[0] - geo[0]) / geo[1]))
            row0 = int(round((og[3] - geo[3]) / geo[5]))
            a = out.GetRasterBand(1).ReadAsArray().astype(np.uint8)
            codes[row0 : row0 + a.shape[0], col0 : col0 + a.shape[1]] = a
            codes.tofile(words[5])
        out = None
        print(dt, flush=True)
    else:
        print("error unknown command", words[0], flush=True)
