// A float32 result in the output type, through the shared quantising store
// (kernels/store.h): the last stage of filters that work in float32.
#pragma OPENCL FP_CONTRACT OFF
#include "store.h"

__kernel void store_image(__global const float *input, __global OUT_T *output, const int count)
{
    const int i = get_global_id(0);
    if (i < count) output[i] = store_value(input[i]);
}
