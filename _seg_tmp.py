import numpy as np, sys, faulthandler; faulthandler.enable()
from pixmig_cl import geodesic as G
rng=np.random.default_rng(1)
r,c,U=map(int,sys.argv[1:4]); dt=sys.argv[4]
img=rng.random((r,c,3)).astype(np.float32)
if dt=='u8': img=(img*255).astype(np.uint8)
out=G.geodesic(img,U, cross=sys.argv[5]=='1'); print('ok', out.shape)
