"""The engine's compile-time codes, shared by the kernels of epdem.kernels.engine and the host
methods of epdem.kernels.dem.DEMEngine."""
from ..normal_laws import N_BELOW_PERMANENT
from ..tangential_laws import T_RESET

ERR_NONE = 0
ERR_CONTACT_SLOTS = 1
ERR_NEIGHBOUR_SLOTS = 2
ERR_MESH_CONTACTS = 3  # a particle touches one mesh wall at more places than it has contact columns
# per-particle energy-ledger terms: work absorbed by its contacts (normal contact, normal damping,
# tangential, rolling), work done on it by moving walls, energy it carried out of the domain,
# energy it brought in when inserted
W_NORMAL, W_DAMPING, W_TANGENTIAL, W_WALL, W_OUTFLOW, W_ROLLING, W_INFLOW = range(7)
LEDGER_TERMS = 7
MAX_WALLS = 31  # walls near a particle are a bit mask in an i32
NO_CLAIM = -2 - MAX_WALLS  # below every contact's partner code (j ≥ 0 a particle, −1 − wi a wall)
# what the force kernel does after the forces (DEMEngine.after_step)
AFTER_NOTHING, AFTER_KICK, AFTER_KICK_DRIFT = 0, 1, 2
# the branch census's table: every normal and tangential branch code (sliding flag included) is an index
CENSUS_NORMAL_CODES, CENSUS_TANGENTIAL_CODES = N_BELOW_PERMANENT + 1, T_RESET + 1
