/* The FMI 2.0 layer (fmus/fmi2/fmi2_functions.c) as the core of the FMI 3.0 binaries: the same
 * state machine, value access and FMU states, its fmi2* functions not exported (only the
 * fmi3* functions of fmi3_functions.c are). */
#define COSIM_FMI2_HIDDEN 1
#include "../fmi2/fmi2_functions.c"
