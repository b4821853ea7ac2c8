/* State of the ODIN plant FMU (see plant_model.c). */
typedef struct {
  double x[6];  /* eta = (x, y, psi) earth-fixed, nu = (u, v, r) body-fixed */
} ModelState;
