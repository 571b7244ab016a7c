// One core's multiply-add peak: 16 independent chains of 512-bit FMAs (docs/speed.md, issue 15).
//
//     gcc -O2 -mavx512f fma_peak.c -o fma_peak && ./fma_peak
#include <stdio.h>
#include <time.h>
#include <immintrin.h>
int main(int argc,char**argv){
  float q=argc; __m512 a0=_mm512_set1_ps(q),a1=_mm512_set1_ps(q+1),a2=_mm512_set1_ps(q+2),a3=_mm512_set1_ps(q+3),a4=_mm512_set1_ps(q+4),a5=_mm512_set1_ps(q+5),a6=_mm512_set1_ps(q+6),a7=_mm512_set1_ps(q+7),a8=_mm512_set1_ps(q+8),a9=_mm512_set1_ps(q+9),a10=_mm512_set1_ps(q+10),a11=_mm512_set1_ps(q+11),a12=_mm512_set1_ps(q+12),a13=_mm512_set1_ps(q+13),a14=_mm512_set1_ps(q+14),a15=_mm512_set1_ps(q+15);
  __m512 w=_mm512_set1_ps(0.9999999f), v=_mm512_set1_ps(1e-7f);
  long m=100000000; struct timespec a,b;
  clock_gettime(CLOCK_MONOTONIC,&a);
  for(long i=0;i<m;i++){
#define F(x) x=_mm512_fmadd_ps(x,w,v);
    F(a0)F(a1)F(a2)F(a3)F(a4)F(a5)F(a6)F(a7)F(a8)F(a9)F(a10)F(a11)F(a12)F(a13)F(a14)F(a15)
  }
  clock_gettime(CLOCK_MONOTONIC,&b);
  double s=(b.tv_sec-a.tv_sec)+(b.tv_nsec-a.tv_nsec)*1e-9;
  __m512 t=_mm512_add_ps(_mm512_add_ps(_mm512_add_ps(a0,a1),_mm512_add_ps(a2,a3)),_mm512_add_ps(_mm512_add_ps(a4,a5),_mm512_add_ps(a6,a7)));
  t=_mm512_add_ps(t,_mm512_add_ps(_mm512_add_ps(_mm512_add_ps(a8,a9),_mm512_add_ps(a10,a11)),_mm512_add_ps(_mm512_add_ps(a12,a13),_mm512_add_ps(a14,a15))));
  float o[16]; _mm512_storeu_ps(o,t);
  printf("FMA GFLOP/s %.1f (%f)\n", m*16.0*32/s/1e9, o[0]);
}
