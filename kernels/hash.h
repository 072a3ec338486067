// Integer hash for device noise: Wellons' "lowbias32", a bijection of uint,
// so distinct seeds give distinct keys.  Noise made from it needs no host data
// and is identical on every device.
#ifndef PIXMIG_HASH_H
#define PIXMIG_HASH_H
inline uint mix(uint h)
{
    h ^= h >> 16;
    h *= 0x7feb352du;
    h ^= h >> 15;
    h *= 0x846ca68bu;
    h ^= h >> 16;
    return h;
}
#endif
