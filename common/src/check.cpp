#include "speculum/common/check.h"
// check.h is header-only; this unit keeps the library non-empty and compiles the header alone.
