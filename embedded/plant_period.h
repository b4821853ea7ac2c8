/* The plant over one period, in double (plant_period.c). */
void plant_period(double Ts, int M, double* x, const double* tau, const double* p,
                  const double* env);
