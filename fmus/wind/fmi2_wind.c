/* The model of the wind FMU binary (compiled with fmus/fmi2/fmi2_functions.c). */
#include "../fmi2/cosim_fmu.h"

const cosim_fmu_model *cosim_fmu_this_model(void)
{
    return cosim_fmu_wind();
}
