// placeholder, replaced by blend.cpp
