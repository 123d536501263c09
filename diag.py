import torch, sys
from tric.core.robot import Robot
from tric.core.world import World
from tric.core.scenes import load_scene_set
from tric.core.control import ControllerConfig
from tric.runs.checkpoint import controller_from_checkpoint
from tric.runs.evaluation import run_method
from tric.core.metrics import grasp_error
r=Robot.load(description='panda'); w=World(r)
m,_=controller_from_checkpoint(sys.argv[1], r)
sc=load_scene_set('panda_validation')[:3]
ro,sb=run_method(m, sc, w, ControllerConfig())
q=ro.q[:,-1]
g=grasp_error(r,q,w.target_sdf(sb))
for k in ['surface','alignment','opposition','tip_sdf']: print(k, g[k])
print('finger q', q[:,-1])
pc=r.link_poses(q,[r.description.palm])[:,0,:3,3]; print('palm-target', pc-sb.target_pose[:,:3,3])
T=r.link_poses(q, r.description.tips)[...,:3,3]; print('tips-target', T-sb.target_pose[:,None,:3,3])
print('palm z', r.link_poses(q,[r.description.palm])[:,0,:3,2])
