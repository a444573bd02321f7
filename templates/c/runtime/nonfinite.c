// Static C of every generated folder (docs/generated_folder.md, "Static C"): at emit the placeholder
// prefix gs_/GS_ becomes name_/NAME_, these // lines are dropped, and an #include of a sibling .c is
// replaced by that file's text. 1 when any of v[0..len) is not finite (x - x is 0 exactly for finite x,
// NaN for Inf and NaN). NAME.c names it NAME_nonfinite; NAME_odmd.c, which inlines it, NAME_odmd_bad.
static int gs_nonfinite(const gs_real *v, int len)
{
    int i;
    for (i = 0; i < len; ++i) {
        if (!(v[i] - v[i] == 0)) {
            return 1;
        }
    }
    return 0;
}
